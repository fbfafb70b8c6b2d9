"""Every result says where it was made: the commit, the CPU with its vector extensions, the library versions."""

from __future__ import annotations

import json
import subprocess
from importlib import metadata
from pathlib import Path

import bidexhd
from bidexhd.algorithms.evaluation_file import write_evaluation
from bidexhd.utils import provenance
from bidexhd.utils.provenance import cpu_model, machine_record

CPUINFO = """processor\t: 0
vendor_id\t: AuthenticAMD
model name\t: AMD EPYC 9B14
flags\t\t: fpu sse2 avx avx2 fma avx512f avx512dq

processor\t: 1
model name\t: AMD EPYC 9B14
flags\t\t: fpu sse2 avx avx2 fma avx512f avx512dq
"""


def test_the_cpu_model_names_its_vector_extensions(tmp_path):
    cpuinfo = tmp_path / "cpuinfo"
    cpuinfo.write_text(CPUINFO)
    assert cpu_model(cpuinfo) == "AMD EPYC 9B14 (avx2, avx512f)"
    cpuinfo.write_text(CPUINFO.replace(" avx2", "").replace(" avx512f", ""))
    assert cpu_model(cpuinfo) == "AMD EPYC 9B14"


def test_the_record_holds_the_installed_versions_and_this_checkout_s_commit():
    record = machine_record()
    assert record["bidexhd"] == bidexhd.__version__ and record["cpu_count"] >= 1
    assert record["versions"]["mujoco"] == metadata.version("mujoco")
    assert record["versions"]["numpy"] == metadata.version("numpy")
    assert set(record["versions"]) == set(provenance.LIBRARIES)
    source = Path(bidexhd.__file__).resolve().parent
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=source, capture_output=True, text=True)
    if head.returncode == 0 and (source.parent.parent / ".git").exists():
        assert record["commit"] == head.stdout.strip() and isinstance(record["dirty"], bool)
    else:  # an installed copy: no commit is claimed
        assert record["commit"] is None


def test_a_copy_inside_another_repository_claims_no_commit(tmp_path):
    other = tmp_path / "project"
    package = other / ".venv" / "lib" / "bidexhd"
    package.mkdir(parents=True)
    subprocess.run(["git", "init", "-q", str(other)], check=True)
    subprocess.run(["git", "-C", str(other), "-c", "user.name=a", "-c", "user.email=a@b", "commit", "-q",
                    "--allow-empty", "-m", "x"], check=True)
    assert provenance._git_state(package) == (None, None)
    assert provenance._git_state(tmp_path) == (None, None)  # no repository at all


def test_an_evaluation_json_carries_the_machine_and_keeps_one_it_was_given(tmp_path):
    result = {"taskset": "t.npz", "taskset_fingerprint": "sha256:0", "splits": {}}
    out = write_evaluation(tmp_path / "a.json", result)
    assert json.loads(out.read_text())["machine"] == json.loads(json.dumps(machine_record()))
    assert "machine" not in result  # the caller's dict is left alone
    given = {**result, "machine": {"cpu": "elsewhere"}}
    assert json.loads(write_evaluation(tmp_path / "b.json", given).read_text())["machine"] == {"cpu": "elsewhere"}
