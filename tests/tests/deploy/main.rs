//! Tests of deploy/: every file parsed and checked against the binaries (`files`), the
//! shared configuration layer's refusals and file precedence (`flags`), and a TLS cluster
//! run from the deploy configs with the ACL enforced (`tls_cluster`). They need openssl
//! (make-certs.sh); systemd-analyze is used when installed.

mod common;
mod files;
mod flags;
mod tls_cluster;
