"""dnaas.plan and friends against the CLI that shares their planner: the same set for the
same mesh and keywords, in every mesh form; refusals with the API's codes; poses and
exports that agree with the set; the GIL released while planning."""

from __future__ import annotations

import io
import json
import subprocess
import threading
import time
import warnings

import numpy as np
import pytest

import dnaas
from conftest import binary, cylinder, write_obj


def without_timings(s: dict) -> dict:
    return {k: v for k, v in s.items() if k != "timings_ms"}


def cli_plan(mesh, *args: str) -> bytes:
    out = subprocess.run(
        [binary("dnaas"), "plan", str(mesh), "--local", *args],
        check=True, capture_output=True,
    )
    return out.stdout


def test_a_path_plans_the_set_the_cli_plans_byte_for_byte(cylinder_obj):
    cli = cli_plan(cylinder_obj, "--seed", "5", "--grasps", "30", "--gripper", "franka-hand")
    cli_set = json.loads(cli)
    ours = dnaas.plan(cylinder_obj, seed=5, grasps=30, gripper="franka-hand")
    assert len(ours["grasps"]) > 0
    assert without_timings(ours) == without_timings(cli_set)
    # Serialised by the planner's own encoder, with the CLI's timings, the bytes are the CLI's.
    ours["timings_ms"] = cli_set["timings_ms"]
    assert dnaas.export(ours) + b"\n" == cli
    # The preset's numbers are in the params, as the CLI's --gripper puts them.
    franka = next(p for p in dnaas.grippers() if p["name"] == "franka-hand")
    assert ours["params"]["gripper"] == franka["gripper"]


def test_every_export_format_is_the_clis(cylinder_obj, tmp_path):
    s = dnaas.plan(cylinder_obj, seed=2, grasps=10)
    for fmt in dnaas.FORMATS:
        out = tmp_path / f"set.{fmt}"
        cli_plan(cylinder_obj, "--seed", "2", "--grasps", "10", "--format", fmt, "--out", str(out))
        if fmt == "json":
            cli_set = json.loads(out.read_bytes())
            s["timings_ms"] = cli_set["timings_ms"]
        assert dnaas.export(s, fmt) == out.read_bytes(), fmt
    g = np.load(io.BytesIO(dnaas.export(s, "graspnet")))
    assert g.shape == (len(s["grasps"]), 17)
    assert g[:, 0].tolist() == [x["quality"]["mean"] for x in s["grasps"]]
    with pytest.raises(dnaas.DnaasError) as e:
        dnaas.export(s, "ply")
    assert e.value.code == "bad_request" and "ply" in e.value.message


def test_arrays_bytes_and_trimesh_plan_the_same_set_as_the_file(cylinder_obj):
    import trimesh

    v, f = cylinder()
    by_path = dnaas.plan(cylinder_obj, seed=9, grasps=20)
    by_arrays = dnaas.plan((v, f), seed=9, grasps=20)
    by_bytes = dnaas.plan(cylinder_obj.read_bytes(), seed=9, grasps=20)
    by_trimesh = dnaas.plan(trimesh.Trimesh(v, f, process=False), seed=9, grasps=20)
    for other in (by_arrays, by_bytes, by_trimesh):
        assert without_timings(other) == without_timings(by_path)
    assert dnaas.mesh_hash((v, f)) == by_path["mesh"]["hash"] == dnaas.mesh_hash(cylinder_obj)
    # Another seed is another set: the comparison above could fail.
    assert dnaas.plan(cylinder_obj, seed=10, grasps=20)["grasps"] != by_path["grasps"]


def test_units_scale_the_mesh_and_their_hint_names_the_keyword(tmp_path):
    v, f = cylinder()
    mm = write_obj(tmp_path / "mm.obj", v * 1000.0, f)
    assert dnaas.mesh_hash(mm, units="mm") == dnaas.mesh_hash((v * 1000.0, f), units="mm")
    assert dnaas.mesh_hash(mm, units="mm") != dnaas.mesh_hash(mm)
    bounds = np.asarray(dnaas.plan(mm, units="mm", grasps=5)["mesh"]["bounds"])
    assert np.allclose(bounds, [v.min(axis=0), v.max(axis=0)], atol=1e-12)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        s = dnaas.plan(mm, grasps=5)  # read in metres: an 80 m cylinder
    texts = [str(w.message) for w in seen if issubclass(w.category, dnaas.PlanWarning)]
    assert any('units="mm"' in t for t in texts), texts
    assert texts == s["mesh"]["warnings"]
    with pytest.raises(dnaas.DnaasError) as e:
        dnaas.mesh_hash(mm, units="inch")
    assert e.value.code == "invalid_params" and "inch" in e.value.message


def test_grasp_poses_are_the_sets_rigid_transforms(cylinder_obj):
    s = dnaas.plan(cylinder_obj, seed=1, grasps=25)
    poses = dnaas.grasp_poses(s)
    assert poses.shape == (len(s["grasps"]), 4, 4) and poses.dtype == np.float64
    for g, p in zip(s["grasps"], poses):
        r = p[:3, :3]
        assert np.allclose(r @ r.T, np.eye(3), atol=1e-9)
        assert np.isclose(np.linalg.det(r), 1.0)
        assert np.allclose(p[3], [0, 0, 0, 1])
        assert np.allclose(p[:3, 0], g["approach"]) and np.allclose(p[:3, 1], g["axis"])
        assert np.allclose(p[:3, 3], g["center"])
    empty = dict(s, grasps=[])
    assert dnaas.grasp_poses(empty).shape == (0, 4, 4)


@pytest.mark.parametrize(
    "keywords, field",
    [
        ({"bogus": 1}, "bogus"),
        ({"grasps": 0}, "grasps"),
        ({"friction": -1.0}, "friction"),
        ({"gripper": "no-such-gripper"}, "no-such-gripper"),
        ({"gripper": {"width": "wide"}}, "gripper.width"),
        ({"profile": "fast"}, "fast"),
    ],
)
def test_a_bad_keyword_is_refused_naming_it(cylinder_obj, keywords, field):
    with pytest.raises(dnaas.DnaasError) as e:
        dnaas.plan(cylinder_obj, **keywords)
    assert e.value.code == "invalid_params"
    assert field in e.value.message
    assert "line 1" not in e.value.message  # no position in the package's own JSON text


def test_numpy_values_are_accepted_as_keywords(cylinder_obj):
    a = dnaas.plan(cylinder_obj, seed=np.int64(4), friction=np.float64(0.4), grasps=8,
                   com=np.zeros(3))
    b = dnaas.plan(cylinder_obj, seed=4, friction=0.4, grasps=8, com=[0.0, 0.0, 0.0])
    assert without_timings(a) == without_timings(b)


def test_a_bad_mesh_is_refused_with_the_loaders_reason(tmp_path):
    with pytest.raises(dnaas.DnaasError) as e:
        dnaas.plan(b"hello world\n")
    assert e.value.code == "invalid_mesh" and "hello" in e.value.message
    v, f = cylinder()
    for bad, words in [(-1, "-1"), (len(v), str(len(v)))]:
        g = f.copy()
        g[3, 1] = bad
        with pytest.raises(dnaas.DnaasError) as e:
            dnaas.plan((v, g))
        assert e.value.code == "invalid_mesh" and "faces[3]" in e.value.message, e.value
        assert words in e.value.message
    with pytest.raises(dnaas.DnaasError) as e:
        dnaas.plan((v[:, :2], f))
    assert e.value.code == "invalid_mesh" and "vertices" in e.value.message
    with pytest.raises(dnaas.DnaasError) as e:
        dnaas.plan((v, f.astype(float)))
    assert e.value.code == "invalid_mesh" and "faces" in e.value.message
    stl = tmp_path / "not.stl"
    write_obj(stl, v, f)  # OBJ text named .stl
    with pytest.raises(dnaas.DnaasError) as e:
        dnaas.plan(stl)
    assert e.value.code == "invalid_mesh" and "STL" in e.value.message and "OBJ" in e.value.message
    with pytest.raises(FileNotFoundError) as e:
        dnaas.plan(tmp_path / "missing.obj")
    assert "missing.obj" in str(e.value)
    with pytest.raises(TypeError):
        dnaas.plan(42)


def test_a_file_over_the_limit_is_refused_before_it_is_read(tmp_path):
    big = tmp_path / "big.obj"
    with open(big, "wb") as f:
        f.truncate(dnaas.MAX_BYTES + 1)  # sparse: nothing is written
    with pytest.raises(dnaas.DnaasError) as e:
        dnaas.plan(big)
    assert e.value.code == "invalid_mesh" and str(dnaas.MAX_BYTES) in e.value.message


def test_threads_do_not_change_the_set(cylinder_obj):
    one = dnaas.plan(cylinder_obj, seed=3, grasps=40, threads=1)
    two = dnaas.plan(cylinder_obj, seed=3, grasps=40, threads=2)
    assert without_timings(one) == without_timings(two)
    with pytest.raises(dnaas.DnaasError) as e:
        dnaas.plan(cylinder_obj, threads=0)
    assert e.value.code == "invalid_params" and "threads" in e.value.message


def test_the_gil_is_released_while_planning():
    """Another Python thread keeps running during the native call: with the GIL held, the
    main thread's loop would stop for the whole plan (one gap as long as the call)."""
    v, f = cylinder(segments=400)
    window = {}

    def work():
        window["start"] = time.perf_counter()
        dnaas.plan((v, f), grasps=300, samples=40, threads=1)
        window["end"] = time.perf_counter()

    t = threading.Thread(target=work)
    stamps = []
    t.start()
    while t.is_alive():
        stamps.append(time.perf_counter())
    t.join()
    start, end = window["start"], window["end"]
    inside = [s for s in stamps if start <= s <= end]
    length = end - start
    assert length > 0.05, f"the plan took {length:.3f} s: too short to tell"
    assert len(inside) > 1000, f"{len(inside)} iterations in {length:.3f} s"
    gaps = np.diff([start, *inside, end])
    print(f"plan {length:.3f} s, {len(inside)} iterations, longest gap {gaps.max():.4f} s")
    assert gaps.max() < 0.5 * length, f"the main thread stalled {gaps.max():.3f} s of {length:.3f} s"
