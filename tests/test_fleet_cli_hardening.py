"""jaxheat fleet's flags, refused before any work: an address that is none, a coordinator or a
peer that never comes (a clear error after --timeout), counts in any notation, work too large
to run, and Ctrl-C (run in-process: each JAX import costs seconds)."""

import socket
import time

import pytest

from jaxheat.apps.cli import main


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("address", ["not a host", "host", ":80", "host:0", "host:http", "host:70000"])
def test_a_coordinator_that_is_no_address_is_refused_naming_the_flag(address, capsys):
    with pytest.raises(SystemExit) as exited:
        main(["fleet", "--coordinator", address, "--num-processes", "2", "--process-id", "1"])
    assert exited.value.code == 2
    assert "--coordinator: must be HOST:PORT" in capsys.readouterr().err


def test_a_missing_coordinator_is_a_clear_error_after_the_timeout(tmp_path):
    started = time.monotonic()
    args = ["fleet", "--homes", "10", "--days", "1", "--out", str(tmp_path / "f"), "--num-processes", "2"]
    with pytest.raises(SystemExit, match=r"--timeout 2 s: the coordinator 127\.0\.0\.1:\d+ .* did not answer"):
        main([*args, "--coordinator", f"127.0.0.1:{_free_port()}", "--process-id", "1", "--timeout", "2"])
    with pytest.raises(
        SystemExit, match=r"--timeout 2 s: 0 of the 1 other process\(es\) .* missing --process-id \[1\]"
    ):
        main([*args, "--coordinator", f"127.0.0.1:{_free_port()}", "--process-id", "0", "--timeout", "2"])
    assert time.monotonic() - started < 30
    with pytest.raises(SystemExit, match=r"cannot resolve the host"):
        main([*args, "--coordinator", "no-such-host.invalid:5000", "--process-id", "1", "--timeout", "2"])


def test_counts_take_any_notation_and_too_large_work_is_refused_up_front(tmp_path, monkeypatch):
    from jaxheat.apps import fleet_cli

    out = str(tmp_path / "f")
    for homes, days, message in [
        ("1e12", "2", r"--homes 1,000,000,000,000 x --days 2 .* tank-steps, more than 1e\+12"),
        ("3e8", "2", r"--homes 300,000,000 x --days 2 .* tank-steps"),
        ("10000", "1000000", r"--days 1,000,000 .* tank-steps"),
    ]:
        with pytest.raises(SystemExit, match=message):
            main(["fleet", "--homes", homes, "--days", days, "--out", out])
    monkeypatch.setenv("JAXHEAT_MEMORY_BYTES", "1e6")
    with pytest.raises(SystemExit, match=r"--homes 1,000 needs about 0\.0014 GB .* more than the 0\.001 GB"):
        main(["fleet", "--homes", "1e3", "--days", "1", "--out", out])
    monkeypatch.delenv("JAXHEAT_MEMORY_BYTES")
    assert fleet_cli.check_size(fleet_cli.FleetReport(homes=1000, days=1)) is None  # 1e3 parses and fits
    with pytest.raises(SystemExit) as exited:
        main(["fleet", "--homes", "1.5", "--out", out])
    assert exited.value.code == 2


def test_ctrl_c_is_one_line_not_a_traceback(monkeypatch, capsys):
    from jaxheat.apps import fleet_cli

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(fleet_cli, "fleet_report", lambda *a, **k: interrupted(a))
    assert main(["fleet", "--homes", "10", "--days", "1"]) == 130
    assert capsys.readouterr().err.strip() == "interrupted"
