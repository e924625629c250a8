"""dnaas.Client against a real coordinator process (two in-process workers, its own sled
directory): the cluster plans the set the package plans locally, progress is reported,
cached sets are found by mesh hash and params hash, and every refusal carries its code."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest

import dnaas
from conftest import cylinder, free_port


def without_timings(s: dict) -> dict:
    return {k: v for k, v in s.items() if k != "timings_ms"}


def test_the_cluster_plans_the_local_set_and_reports_progress(coordinator, cylinder_obj):
    client = dnaas.Client(coordinator.url)
    seen = []
    remote = client.plan(cylinder_obj, progress=seen.append, seed=11, grasps=40,
                         gripper={"preset": "robotiq-2f-85", "offset": 0.01})
    local = dnaas.plan(cylinder_obj, seed=11, grasps=40,
                       gripper={"preset": "robotiq-2f-85", "offset": 0.01})
    assert len(remote["grasps"]) > 0
    assert without_timings(remote) == without_timings(local)
    assert seen, "progress was never called"
    assert seen[-1]["state"] == "done"
    assert {s["state"] for s in seen} <= {"queued", "running", "done"}
    assert all(s["job_id"] == seen[0]["job_id"] for s in seen)
    # The listing names the upload by its file name.
    assert any(m["hash"] == remote["mesh"]["hash"] and m["name"] == "cylinder.obj"
               for m in client.meshes())


def test_a_cached_set_is_found_by_mesh_hash_and_params_hash(coordinator, cylinder_obj):
    client = dnaas.Client(coordinator.url)
    up = client.upload(cylinder_obj)
    assert up["mesh_hash"] == dnaas.mesh_hash(cylinder_obj)
    first = client.submit(up["mesh_hash"], seed=12, grasps=15)
    assert first["cached"] is False and first["job_id"]
    done = client.wait(first["job_id"])
    again = client.submit(up["mesh_hash"], seed=12, grasps=15)
    assert again["cached"] is True and again["params_hash"] == done["params_hash"]
    assert without_timings(client.wait(again)) == without_timings(done)
    entries = client.grasp_sets(up["mesh_hash"])
    assert done["params_hash"] in [e["params_hash"] for e in entries]
    stored = client.grasp_set(up["mesh_hash"], done["params_hash"])
    assert stored == done
    npy = client.grasp_set(up["mesh_hash"], done["params_hash"], format="graspnet")
    assert npy == dnaas.export(done, "graspnet")
    assert np.load(io.BytesIO(npy)).shape == (len(done["grasps"]), 17)


def test_arrays_upload_as_the_same_mesh(coordinator):
    client = dnaas.Client(coordinator.url)
    v, f = cylinder(segments=20)
    up = client.upload((v, f), name="arrays")
    assert up["mesh_hash"] == dnaas.mesh_hash((v, f))
    assert up["faces"] == len(f)


def test_a_job_can_be_cancelled_and_a_wait_times_out(coordinator):
    client = dnaas.Client(coordinator.url)
    up = client.upload(cylinder(segments=400))
    job = client.submit(up["mesh_hash"], grasps=2000, samples=1000, seed=99)
    with pytest.raises(dnaas.DnaasError) as e:
        client.wait(job, timeout=0.0)
    assert e.value.code == "timeout" and job["job_id"] in e.value.message
    status = client.cancel(job)
    assert status["job_id"] == job["job_id"]
    with pytest.raises(dnaas.DnaasError) as e:
        client.wait(job, timeout=30)
    assert e.value.code == "job_cancelled"


def test_refusals_carry_the_apis_code_and_status(coordinator, cylinder_obj):
    client = dnaas.Client(coordinator.url)
    cases = [
        (lambda: client.grasp_sets("0" * 64), "unknown_mesh", 404),
        (lambda: client.submit("0" * 64), "unknown_mesh", 404),
        (lambda: client.status("not-a-job"), "unknown_job", 404),
        (lambda: client.upload(b"hello world\n"), "invalid_mesh", 422),
        (lambda: client.upload(cylinder_obj, units="inch"), "bad_request", 400),
    ]
    up = client.upload(cylinder_obj)
    cases.append((lambda: client.submit(up["mesh_hash"], grasps=0), "invalid_params", 400))
    cases.append((lambda: client.submit(up["mesh_hash"], bogus=1), "bad_request", 400))
    for call, code, status in cases:
        with pytest.raises(dnaas.DnaasError) as e:
            call()
        assert (e.value.code, e.value.status) == (code, status), e.value
        assert e.value.message


def test_no_coordinator_is_an_unreachable_error():
    client = dnaas.Client(f"http://127.0.0.1:{free_port()}", timeout=5)
    with pytest.raises(dnaas.DnaasError) as e:
        client.meshes()
    assert e.value.code == "unreachable" and e.value.status is None
    assert "127.0.0.1" in e.value.message


def test_the_coordinators_presets_are_the_packages(coordinator):
    assert dnaas.Client(coordinator.url).grippers() == dnaas.grippers()
    assert len(dnaas.Client(coordinator.url).workers()) >= 2
