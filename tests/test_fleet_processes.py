"""The fleet on two processes (jax.distributed, CPU collectives): the same run as on one, bit for bit."""

import json
import os
import socket
import subprocess
import sys

from jaxheat.apps.cli import main

ARGS = ["fleet", "--homes", "97", "--days", "1", "--event", "shed@17:2", "--controllers", "coordinated",
        "--no-progress"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_two_processes_run_the_fleet_of_one_bit_for_bit(tmp_path):
    port = _free_port()
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1", "JAX_PLATFORMS": "cpu"}
    code = "import sys; from jaxheat.apps.cli import main; sys.exit(main(sys.argv[1:]))"
    procs = [subprocess.Popen([sys.executable, "-c", code, *ARGS, "--out", str(tmp_path / "two"),
                               "--coordinator", f"127.0.0.1:{port}", "--num-processes", "2", "--process-id", str(i)],
                              env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for i in range(2)]
    assert main([*ARGS, "--out", str(tmp_path / "one")]) == 0  # meanwhile, the same fleet on this process
    outputs = [p.communicate(timeout=240)[0] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outputs
    assert "on 2 processes" in outputs[0]
    assert (tmp_path / "one" / "fleet.csv").read_bytes() == (tmp_path / "two" / "fleet.csv").read_bytes()
    one, two = (json.loads((tmp_path / d / "summary.json").read_text())["runs"] for d in ("one", "two"))
    assert one == two and one[1]["steps_over_limit"] == 0
