"""testbed sweep: every input that cannot be used is one line on stderr naming the input, the value
and what is allowed; exit status 2, no traceback, no file written or changed."""

import json
import socket

import pytest

from antenna_testbed.orchestrator.frontends.cli import main

GOOD = ["--scenario", "small-step", "--grid", "RateLoop.k_rate=1.0"]

# (argv after "sweep", exit code, a fragment of stderr)
COMMAND_LINE = [
    (["--scenario", "small-step", "--grid", "X=1:2:0"], 2, "--grid 'X=1:2:0': 'X' is not COMPONENT.PARAM"),
    (["--scenario", "small-step", "--grid", "RateLoop.k_rate=1:2:0"], 2,
     "--grid 'RateLoop.k_rate=1:2:0': grid RateLoop.k_rate num = 0 is not allowed; allowed: a whole number, 1 or more"),
    (["--scenario", "small-step", "--grid", "RateLoop.k_rate=1:2:x"], 2, "NUM 'x' is not a whole number"),
    (["--scenario", "small-step", "--grid", "RateLoop.k_rate=1:2"], 2, "'1:2' is not START:STOP:NUM"),
    (["--scenario", "small-step", "--grid", "RateLoop.k_rate=1:2:1"], 2, "num = 1 with start 1 != stop 2"),
    (["--scenario", "small-step", "--grid", "RateLoop.k_rate=a,b"], 2,
     "--grid 'RateLoop.k_rate=a,b': RateLoop.k_rate = 'a' is not a number; allowed: numbers from 0 to 100"),
    (["--scenario", "small-step", "--grid", "RateLoop.k_rate=1,,2"], 2, "is not a list of values"),
    (["--scenario", "small-step", "--grid", "RateLoop.k_rate="], 2, "'' is not a list of values"),
    (["--scenario", "small-step", "--grid", "RateLoop.k_rate"], 2, "--grid 'RateLoop.k_rate': expected COMPONENT.PARAM="),
    (["--scenario", "small-step", "--grid", "RateLoop.k_rate=1,500"], 2,
     "RateLoop.k_rate = 500 1 is out of range; allowed: 0 to 100"),
    (["--scenario", "small-step", "--grid", "RateLoop.k_pp=1"], 2,
     "--grid 'RateLoop.k_pp=1': unknown parameter 'k_pp' of RateLoop; allowed: k_rate, k_rp"),
    (["--scenario", "small-step", "--grid", "Motor.k=1"], 2, "unknown component 'Motor' in 'Motor.k'; allowed: Plant"),
    (["--scenario", "small-step", "--grid", "Backlash.mode=1.5"], 2, "Backlash.mode = 1.5 is not an integer"),
    (["--scenario", "small-step", "--random", "RateLoop.k_rate=2:1", "--samples", "3"], 2,
     "random RateLoop.k_rate: min 2 > max 1; allowed: min <= max"),
    (["--scenario", "small-step", "--random", "RateLoop.k_rp=0:1:log", "--samples", "3"], 2,
     "log = true with min 0; allowed: min > 0"),
    (["--scenario", "small-step", "--random", "RateLoop.k_rate=1:2:lin", "--samples", "3"], 2,
     "'1:2:lin' is not MIN:MAX or MIN:MAX:log"),
    (["--scenario", "small-step", "--random", "RateLoop.k_rate=0:500", "--samples", "3"], 2,
     "RateLoop.k_rate = 500 1 is out of range"),
    (["--scenario", "small-step", "--random", "Backlash.mode=1:2", "--samples", "3"], 2,
     "Backlash.mode is Integer; allowed for it: {values = [...]}"),
    (["--scenario", "small-step", "--random", "RateLoop.k_rate=1:x", "--samples", "3"], 2, "MAX 'x' is not a number"),
    (["--scenario", "small-step", "--random", "RateLoop.k_rate=1:2"], 2, "random: samples missing"),
    (["--scenario", "small-step", "--random", "RateLoop.k_rate=1:2", "--samples", "0"], 2,
     "--samples 0 is not allowed; allowed: a whole number, 1 or more"),
    (["--scenario", "small-step", "--random", "RateLoop.k_rate=1:2", "--samples", "2", "--seed", "-1"], 2,
     "--seed -1 is not allowed; allowed: a whole number, 0 or more"),
    (["--scenario", "small-step", "--grid", "RateLoop.k_rate=1", "--random", "RateLoop.k_rp=1:2",
      "--samples", "2"], 2, "--random: the sweep has a grid (--grid); allowed: a grid or a random sample, not both"),
    (["--scenario", "small-step", "--grid", "RateLoop.k_rate=1,1.1", "--set", "RateLoop.k_rate=0.9"], 2,
     "RateLoop.k_rate: both a fixed value (set, --set) and swept (grid); allowed: one of them"),
    (["--scenario", "medium-step", "--grid", "RateLoop.k_rate=1"], 2,
     "--scenario 'medium-step' is not allowed; allowed: small-step, large-step"),
    (["--grid", "RateLoop.k_rate=1"], 2, "the command line: no scenario; allowed: --scenario"),
    (["--scenario", "small-step"], 2, "nothing to sweep; allowed: a [grid] or [random] table, or --grid / --random"),
    (["--scenario", "small-step", "--grid", "RateLoop.k_rate=1", "--stop-time", "0"], 2,
     "--stop-time 0 is not allowed; allowed: 0.005 to"),
    (["--scenario", "command", "--grid", "RateLoop.k_rate=1"], 2, "scenario command needs a command file"),
    (["--scenario", "frequency-response", "--frequencies", "1,x", "--grid", "RateLoop.k_rate=1"], 2,
     "--frequencies '1,x': frequency 'x' is not a number"),
    (["--scenario", "frequency-response", "--frequencies", "0,500", "--grid", "RateLoop.k_rate=1"], 2,
     "frequencies_hz = [0.0, 500.0] is not allowed; allowed: distinct frequencies between 0 and 100 Hz"),
    (["--scenario", "frequency-response", "--amplitude", "-1", "--grid", "RateLoop.k_rate=1"], 2,
     "--amplitude -1 is not allowed; allowed: a positive number"),
    (["--scenario", "small-step", "--loop", "rate", "--grid", "RateLoop.k_rate=1"], 2,
     "frequency_response given with scenario 'small-step'; allowed: only with scenario frequency-response"),
    ([*GOOD, "--set", "Plant.encoder_resolution=fine"], 2,
     "--set 'Plant.encoder_resolution=fine': Plant.encoder_resolution = 'fine' is not a number"),
    ([*GOOD, "--name", "../elsewhere"], 2, "--name: name = '../elsewhere' is not allowed"),
    ([*GOOD, "--workers", "0"], 2, "--workers 0 is not allowed; allowed: 1 or more"),
    ([*GOOD, "--workers", "2", "--serial"], 2, "--workers 2 with --serial: allowed: --workers only for the local"),
    ([*GOOD, "--serial", "--scheduler", "tcp://127.0.0.1:1"], 2, "--serial and --scheduler exclude each other"),
    ([*GOOD, "--resume", "--force"], 2, "--resume and --force exclude each other"),
    ([*GOOD, "--connect-timeout", "0"], 2, "--connect-timeout 0 is not allowed; allowed: a positive number"),
    ([*GOOD, "--scheduler", "foo"], 2, "--scheduler 'foo' is not a Dask scheduler address; allowed: tcp://HOST:PORT"),
    ([*GOOD, "--scheduler", "tcp://127.0.0.1:99999"], 2, "--scheduler 'tcp://127.0.0.1:99999' is not a Dask"),
    ([*GOOD, "--scheduler", "ftp://127.0.0.1:21"], 2, "protocol 'ftp' is not allowed; allowed: tcp://HOST:PORT"),
    # with --force too: a sweep that cannot start overwrites nothing
    ([*GOOD, "--scheduler", "tcp://no-such-host.invalid:8786", "--force"], 2, "host 'no-such-host.invalid' not found"),
    ([*GOOD, "--resume"], 2, "--resume: nothing to resume"),
]

# (spec file text, fragment of stderr after "sweep spec <path>: ")
SPEC_FILES = [
    ('scenario = "small-step"\n[grid\n', "is not valid TOML"),
    ('scenario = "small-step"\ngird = 1\n', "unknown key(s) gird; allowed: name, scenario"),
    ('scenario = "small-step"\ngrid = 3\n', "grid = 3 is not allowed; allowed: a table of parameters"),
    ('scenario = "small-step"\n[grid]\n"RateLoop.k_rate" = "fast"\n',
     "grid RateLoop.k_rate = 'fast' is not allowed; allowed: a list of values, or {start, stop, num}"),
    ('scenario = "small-step"\n[grid]\n"RateLoop.k_rate" = ["a", "b"]\n', "RateLoop.k_rate = 'a' is not a number"),
    ('scenario = "small-step"\n[grid]\n"RateLoop.k_rate" = [true]\n', "RateLoop.k_rate = True is not a number"),
    ('scenario = "small-step"\n[grid]\n"RateLoop.k_rate" = []\n', "grid RateLoop.k_rate has no values"),
    ('scenario = "small-step"\n[grid]\n"RateLoop.k_rate" = {start = 1, stop = 2, num = 0.5}\n',
     "grid RateLoop.k_rate num = 0.5 is not a whole number"),
    ('scenario = "small-step"\n[grid]\n"RateLoop.k_rate" = {start = "1", stop = 2, num = 3}\n',
     "grid RateLoop.k_rate start = '1' is not a finite number"),
    ('scenario = "small-step"\n[grid]\n"RateLoop.k_rate" = {start = 1, stop = 2}\n',
     "grid RateLoop.k_rate = {'start': 1, 'stop': 2} is not allowed"),
    ('scenario = "small-step"\n[grid]\nk_rate = [1.0]\n', "'k_rate' is not COMPONENT.PARAM"),
    ('scenario = "small-step"\n[random]\nsamples = "ten"\n[random.parameters]\n"RateLoop.k_rate" = {min = 1, max = 2}\n',
     "samples = 'ten' is not a whole number"),
    ('scenario = "small-step"\n[random]\nsamples = 2\nseeds = 1\n[random.parameters]\n"RateLoop.k_rate" = {min = 1, max = 2}\n',
     "random: unknown key(s) seeds; allowed: samples, seed, parameters"),
    ('scenario = "small-step"\n[random]\nsamples = 2\n[random.parameters]\n"RateLoop.k_rate" = [1, 2]\n',
     "random RateLoop.k_rate = [1, 2] is not allowed; allowed: {min, max}"),
    ('scenario = "small-step"\n[random]\nsamples = 2\n', "random parameters = None is not allowed"),
    ('scenario = "small-step"\nstop_time = "long"\n[grid]\n"RateLoop.k_rate" = [1.0]\n',
     "stop_time = 'long' is not a finite number"),
    ('scenario = "small-step"\nmaster = "newton"\n[grid]\n"RateLoop.k_rate" = [1.0]\n',
     "master = 'newton' is not allowed; allowed: gauss-seidel, jacobi"),
    ('scenario = 3\n[grid]\n"RateLoop.k_rate" = [1.0]\n', "scenario = 3 is not allowed; allowed: small-step"),
    ('name = "../x"\nscenario = "small-step"\n[grid]\n"RateLoop.k_rate" = [1.0]\n', "name = '../x' is not allowed"),
    ('scenario = "small-step"\nset = 1\n[grid]\n"RateLoop.k_rate" = [1.0]\n', "set = 1 is not allowed"),
    ('scenario = "small-step"\n[set]\n"Plant.encoder_resolution" = true\n[grid]\n"RateLoop.k_rate" = [1.0]\n',
     "Plant.encoder_resolution = True is not a number"),
    ('scenario = "frequency-response"\n[frequency_response]\nloop = "speed"\n[grid]\n"RateLoop.k_rate" = [1.0]\n',
     "frequency_response loop = 'speed' is not allowed; allowed: position, rate"),
    ('scenario = "frequency-response"\n[frequency_response]\nfrequencies_hz = "1,2"\n[grid]\n"RateLoop.k_rate" = [1.0]\n',
     "frequencies_hz = '1,2' is not allowed; allowed: a list of frequencies, Hz"),
    ('scenario = "frequency-response"\n[frequency_response]\nperiods = 0\n[grid]\n"RateLoop.k_rate" = [1.0]\n',
     "frequency_response periods = 0 is not allowed"),
    ('scenario = "small-step"\n[grid]\n"RateLoop.k_rate" = [1.0]\n'
     '[random]\nsamples = 2\n[random.parameters]\n"RateLoop.k_rp" = {min = 1, max = 2}\n',
     "both a grid and a random sample; allowed: one of them"),
]


@pytest.fixture
def results(tmp_path):
    """A results folder that holds a sweep's files already: they must come out unchanged."""
    out = tmp_path / "results"
    out.mkdir()
    (out / "sweep-small-step.csv").write_text("run,status\n0,ok\n")
    (out / "sweep-small-step.json").write_text("{}\n")
    return out


def snapshot(folder):
    return {p.name: p.read_bytes() for p in folder.iterdir()}


def refused(argv, fmus_dir, out, capsys, code, fragment):
    before = snapshot(out)
    got = main(["--fmus", str(fmus_dir), "sweep", *argv, "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert got == code, err
    assert len(lines) == 1 and lines[0].startswith("testbed: error: "), err
    assert fragment in lines[0]
    assert "Traceback" not in err
    assert snapshot(out) == before          # nothing written, nothing overwritten


@pytest.mark.parametrize("argv, code, fragment", COMMAND_LINE, ids=[" ".join(c[0][2:]) or " ".join(c[0])
                                                                    for c in COMMAND_LINE])
def test_a_bad_option_is_one_line_naming_it(argv, code, fragment, fmus_dir, results, capsys):
    refused(argv, fmus_dir, results, capsys, code, fragment)


@pytest.mark.parametrize("text, fragment", SPEC_FILES, ids=[f"spec{i}" for i in range(len(SPEC_FILES))])
def test_a_bad_spec_file_is_one_line_naming_the_file_and_key(text, fragment, fmus_dir, results, tmp_path, capsys):
    spec = tmp_path / "bad.toml"
    spec.write_text(text)
    refused([str(spec)], fmus_dir, results, capsys, 2, f"sweep spec {spec}: {fragment}")


def test_an_unreadable_spec_file_is_one_line_naming_it(fmus_dir, results, tmp_path, capsys):
    missing = tmp_path / "missing.toml"
    refused([str(missing)], fmus_dir, results, capsys, 2, f"sweep spec {missing}: no such file")
    refused([str(tmp_path)], fmus_dir, results, capsys, 2, f"sweep spec {tmp_path}: is a folder")
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"scenario = \"\xff\xfe\"\n")
    refused([str(binary)], fmus_dir, results, capsys, 2, f"sweep spec {binary}: is not UTF-8 text")


def test_a_scheduler_where_nothing_listens_fails_fast(fmus_dir, results, capsys):
    import time

    with socket.socket() as s:       # a free port on 127.0.0.1 that nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    t0 = time.monotonic()
    refused([*GOOD, "--scheduler", f"tcp://127.0.0.1:{port}", "--connect-timeout", "120", "--force"], fmus_dir, results,
            capsys, 2, f"--scheduler tcp://127.0.0.1:{port}: nothing listens at 127.0.0.1:{port} (connection refused)")
    assert time.monotonic() - t0 < 60      # not the 120 s of --connect-timeout


def test_resuming_with_another_specs_journal_is_refused(fmus_dir, results, capsys):
    journal = results / "sweep-small-step.journal.jsonl"
    journal.write_text(json.dumps({"journal": 1, "spec_hash": "0123456789abcdef", "runs": 1}) + "\n")
    refused([*GOOD, "--resume"], fmus_dir, results, capsys, 2,
            f"--resume: {journal} belongs to another sweep (spec hash 0123456789abcdef, this one ")
    # and without --resume an unfinished journal is not overwritten either
    refused(GOOD, fmus_dir, results, capsys, 2, f"{journal} holds an unfinished sweep; allowed: --resume")


def test_missing_fmus_are_one_line(tmp_path, results, capsys):
    refused(GOOD, tmp_path / "nofmus", results, capsys, 2, "testbed.ssp not found; run 'testbed build' first")


def test_the_help_is_plain_text_with_examples_that_parse(capsys):
    with pytest.raises(SystemExit):
        main(["sweep", "--help"])
    text = capsys.readouterr().out
    assert "``" not in text and "::" not in text
    assert "Plant.encoder_resolution=0 --loop position" in text


def test_a_journal_that_is_a_symbolic_link_is_refused_and_its_target_kept(fmus_dir, results, tmp_path, capsys):
    other = tmp_path / "precious.txt"
    other.write_text("keep me\n")
    journal = results / "sweep-small-step.journal.jsonl"
    journal.symlink_to(other)
    got = main(["--fmus", str(fmus_dir), "sweep", *GOOD, "--out", str(results), "--quiet", "--force", "--serial"])
    err = capsys.readouterr().err
    assert got != 0 and f"{journal} is a symbolic link" in err, err
    assert other.read_text() == "keep me\n"


def _server(answer):
    """A TCP server on 127.0.0.1 that answers each connection with ``answer`` (None: never answers);
    (its address, a function that stops it)."""
    import threading

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    server.settimeout(0.2)
    stop = threading.Event()
    held = []

    def serve():
        while not stop.is_set():
            try:
                conn, _ = server.accept()
            except OSError:
                continue
            held.append(conn)
            if answer is not None:
                try:
                    conn.recv(65536)
                    conn.sendall(answer)
                except OSError:
                    pass
    thread = threading.Thread(target=serve, daemon=True)
    thread.start()

    def close():
        stop.set()
        thread.join(5)
        for conn in held:
            conn.close()
        server.close()
    return f"tcp://127.0.0.1:{server.getsockname()[1]}", close


@pytest.mark.parametrize("answer, said", [
    (b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n" * 4, "is not a Dask scheduler"),
    (None, "no Dask scheduler answered within 3 s"),
])
def test_a_scheduler_address_where_something_else_answers_fails_within_the_timeout(fmus_dir, results, capsys,
                                                                                  answer, said):
    """An HTTP server, or a socket that accepts and never answers, where a Dask scheduler should be:
    one line within --connect-timeout (and a little), never a hang or a MemoryError."""
    import time

    address, close = _server(answer)
    try:
        t0 = time.monotonic()
        refused([*GOOD, "--scheduler", address, "--connect-timeout", "3", "--force"], fmus_dir, results, capsys, 2,
                said)
        assert time.monotonic() - t0 < 30
    finally:
        close()
