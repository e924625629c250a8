//! Multi-process and fault tests of the dnaas cluster (see tests/tests/).
