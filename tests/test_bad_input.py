"""Every bad input is one clear line: it names the input, the value and what is allowed; the exit
status is not zero; there is no traceback; nothing the user had is overwritten.

One table across the command line, command files (in the forms spreadsheets and text
editors write), system packages, parameter sets, FMU files and sweep specifications.
Each case builds its input in a temporary folder and runs the command in this process;
a results folder with an earlier result in it stands beside every case, and must be
unchanged after it. docs/RELIABILITY.md gives the figures of this table.
"""

import codecs
import zipfile
from pathlib import Path

import pytest

from antenna_testbed.orchestrator.frontends import cli
from antenna_testbed.orchestrator.engine import system

SENTINEL = "time,PositionController.position_command\n0.0,0.0\n"


class Ctx:
    """What a case can use: a scratch folder, the session's FMUs and package, and editors of them."""

    def __init__(self, tmp, fmus_dir, ssp):
        self.tmp, self.fmus_dir, self.ssp = tmp, fmus_dir, ssp
        self.out = tmp / "results"

    def file(self, name, data):
        path = self.tmp / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data if isinstance(data, bytes) else data.encode())
        return str(path)

    def package(self, edit_member):
        """A folder with a testbed.ssp whose members pass through ``edit_member(name, bytes) -> bytes or None``."""
        folder = self.tmp / "pkg"
        folder.mkdir(exist_ok=True)
        with zipfile.ZipFile(self.ssp) as src, zipfile.ZipFile(folder / "testbed.ssp", "w") as dst:
            for item in src.infolist():
                data = edit_member(item.filename, src.read(item))
                if data is not None:
                    dst.writestr(item, data)
        return str(folder)

    def ssv(self, component, old, new):
        return self.package(lambda n, d: d.replace(old.encode(), new.encode()) if n == f"resources/{component}.ssv" else d)

    def fmu(self, component, edit_inner):
        """A package whose ``component`` FMU's members pass through ``edit_inner``."""
        def edit(name, data):
            if name != f"resources/{component}.fmu":
                return data
            inner = self.tmp / "inner.fmu"
            (self.tmp / "orig.fmu").write_bytes(data)
            with zipfile.ZipFile(self.tmp / "orig.fmu") as src, zipfile.ZipFile(inner, "w") as dst:
                for item in src.infolist():
                    body = edit_inner(item.filename, src.read(item))
                    if body is not None:
                        dst.writestr(item, body)
            return inner.read_bytes()
        return self.package(edit)

    def run(self, *argv, fmus=None):
        return ["--fmus", fmus or str(self.fmus_dir), "run", *argv, "--out", str(self.out), "--quiet"]


CASES = [
    # ---------------------------------------------------------------- command line
    ("cli-unknown-scenario", lambda c: c.run("small-stepp"), "unknown scenario 'small-stepp'; allowed: small-step"),
    ("cli-set-unknown-component", lambda c: c.run("small-step", "--set", "Foo.k=1"), "unknown component 'Foo'; allowed"),
    ("cli-set-unknown-parameter", lambda c: c.run("small-step", "--set", "RateLoop.kp=1"),
     "unknown parameter 'kp' of RateLoop; allowed: k_rate, k_rp"),
    ("cli-set-not-a-number", lambda c: c.run("small-step", "--set", "RateLoop.k_rate=fast"), "'fast' is not a number"),
    ("cli-set-digit-separator", lambda c: c.run("small-step", "--set", "RateLoop.k_rate=1_0"), "'1_0' is not a number"),
    ("cli-call-timeout-zero", lambda c: c.run("small-step", "--call-timeout", "0"),
     "call time limit 0.0 s is not allowed; allowed: a positive number of seconds"),
    ("cli-call-timeout-nan", lambda c: c.run("small-step", "--call-timeout", "nan"),
     "call time limit nan s is not allowed; allowed: a positive number of seconds"),
    ("cli-set-nan", lambda c: c.run("small-step", "--set", "RateLoop.k_rate=nan"), "'nan' is not finite"),
    ("cli-set-inf", lambda c: c.run("small-step", "--set", "Plant.J_a=inf"), "'inf' is not finite"),
    ("cli-set-out-of-range", lambda c: c.run("small-step", "--set", "Backlash.countertorque_ratio=0.3"),
     "is out of range; allowed: 0 to 0.15"),
    ("cli-set-negative-angle", lambda c: c.run("small-step", "--set", "Plant.encoder_resolution=-1"),
     "-1 deg is out of range; allowed: 0 to 1 deg"),
    ("cli-set-integer-fraction", lambda c: c.run("small-step", "--set", "Plant.substeps=2.5"), "is not an integer"),
    ("cli-set-boolean-junk", lambda c: c.run("small-step", "--set", "PositionController.cpp_enabled=maybe"),
     "is not a Boolean; allowed: true, false"),
    ("cli-set-mode-out-of-range", lambda c: c.run("small-step", "--set", "Backlash.mode=3"), "allowed: 1 to 2"),
    ("cli-set-no-component", lambda c: c.run("small-step", "--set", "k_rate=1"), "expected COMPONENT.PARAM=VALUE"),
    ("cli-set-no-value", lambda c: c.run("small-step", "--set", "RateLoop.k_rate"), "expected COMPONENT.PARAM=VALUE"),
    ("cli-inconsistent-parameters", lambda c: c.run("small-step", "--set", "Backlash.theta_2=3"),
     "theta_2 = 3.0 must exceed theta_1 = 5.0"),
    ("cli-stop-negative", lambda c: c.run("small-step", "--stop-time", "-1"), "--stop-time -1.0 must be a positive"),
    ("cli-stop-zero", lambda c: c.run("small-step", "--stop-time", "0"), "must be a positive number of seconds"),
    ("cli-stop-nan", lambda c: c.run("small-step", "--stop-time", "nan"), "must be a positive number of seconds"),
    ("cli-stop-off-grid", lambda c: c.run("small-step", "--stop-time", "0.0123"),
     "must be a positive whole multiple of the 0.005 s step"),
    ("cli-stop-huge", lambda c: c.run("small-step", "--stop-time", "1e300"), "allowed: at most 1e12 steps"),
    ("cli-step-size-zero", lambda c: c.run("small-step", "--step-size", "0"),
     "communication step 0.0 s is not allowed; allowed: 1e-6 to 1 s"),
    ("cli-step-size-not-a-divisor", lambda c: c.run("small-step", "--step-size", "0.003"),
     "communication step 0.003 s does not divide the controllers' 5 ms sample period; allowed: 5 ms divided by a "
     "whole number"),
    ("cli-step-size-longer-than-a-sample", lambda c: c.run("small-step", "--step-size", "0.01"),
     "communication step 0.01 s does not divide the controllers' 5 ms sample period"),
    ("cli-command-without-file", lambda c: c.run("command"), "run command needs a FILE.csv"),
    ("cli-file-without-command", lambda c: c.run("small-step", c.file("x.csv", "0,0\n")), "takes no file"),
    ("cli-out-is-a-file", lambda c: ["--fmus", str(c.fmus_dir), "run", "small-step", "--out",
                                     c.file("blocker", "x"), "--quiet"], "is a file, not a folder"),
    ("cli-existing-result", lambda c: c.run("rate-offset-5"),
     "rate-offset-5.csv, rate-offset-5.json already exist in"),
    ("cli-no-package", lambda c: c.run("small-step", fmus=str(c.tmp / "nowhere")),
     "nowhere/testbed.ssp (--fmus"),
    ("cli-validate-no-fmus", lambda c: ["--fmus", str(c.tmp), "validate"], "Plant.fmu not found; run 'testbed build'"),
    ("cli-system-missing", lambda c: c.run("small-step", "--system", str(c.tmp / "testbed-lqq.ssp")),
     "testbed-lqq.ssp: no such file, not an SSP package; allowed: a package file"),
    ("cli-system-a-folder", lambda c: c.run("small-step", "--system", str(c.tmp)), "a folder, not an SSP package"),
    ("cli-gain-the-package-lacks", lambda c: c.run("small-step", "--system", str(c.fmus_dir / "testbed-lqg.ssp"),
                                                   "--set", "RateLoop.k_rate=0.3"),
     "unknown component(s) RateLoop: not in"),
    ("cli-design-at-run-time", lambda c: c.run("small-step", "--system", str(c.fmus_dir / "testbed-lqg.ssp"),
                                               "--set", "LQGDesign.design_wind_speed=8"),
     "LQGDesign's values are build-time values"),
    ("cli-torque-the-wind-feeds", lambda c: c.run("disturbance-step", "--system",
                                                  str(c.fmus_dir / "testbed-wind.ssp")),
     "input 'Plant.disturbance_torque' is fed by Wind.disturbance_torque"),
    ("cli-wind-band-empty", lambda c: c.run("wind-gusts", "--set", "Wind.f_min=60"),
     "Wind.f_max = 50.0 Hz must exceed Wind.f_min = 60.0 Hz"),
    ("cli-crosscheck-out-is-a-file", lambda c: ["--fmus", str(c.fmus_dir), "crosscheck", "small-step", "--out",
                                                c.file("cc-blocker", "x")], "is a file, not a folder"),
    ("cli-crosscheck-unknown-scenario", lambda c: ["--fmus", str(c.fmus_dir), "crosscheck", "big-step", "--out",
                                                   str(c.tmp / "cc")], "unknown scenario 'big-step'"),
    # ---------------------------------------------------------------- command files
    ("cmd-missing", lambda c: c.run("command", str(c.tmp / "absent.csv")), "absent.csv not found"),
    ("cmd-a-folder", lambda c: c.run("command", str(c.tmp)), "is a folder; allowed: a text file of time (s)"),
    ("cmd-utf8-mark-then-latin1", lambda c: c.run("command", c.file("bom.csv", codecs.BOM_UTF8 + "t,v\n0,0\n1,1 \u00b0\n"
                                                                    .encode("latin-1"))),
     "begins as UTF-8 text (a byte-order mark) but is not valid UTF-8"),
    ("cmd-binary", lambda c: c.run("command", c.file("bin.csv", b"\x00\x01\x02PK\x03\x04" * 20)),
     "is not a text file (it holds NUL bytes)"),
    ("cmd-empty", lambda c: c.run("command", c.file("empty.csv", "")), "has no rows"),
    ("cmd-long-line", lambda c: c.run("command", c.file("long.csv", "time,value\n0," + "1" * 5000 + "\n")),
     "line 2: 5002 characters; allowed: up to 1000 (a row is a time and a value)"),
    ("cmd-value-past-any-travel", lambda c: c.run("command", c.file("far.csv", "time,value\n0,0\n1,1e308\n")),
     "line 3: the value 1e308 deg is past the 3600 deg a command may reach (ten turns)"),
    ("cmd-one-row", lambda c: c.run("command", c.file("one-row.csv", "time,value\n0,0.5\n")),
     "spans 0 s (1 row), less than one 5 ms sample period; give a stop time (--stop-time)"),
    ("cmd-a-nanosecond", lambda c: c.run("command", c.file("ns.csv", "time,value\n0,0\n1e-9,0.5\n")),
     "spans 1e-09 s (2 rows), less than one 5 ms sample period"),
    ("cmd-digit-separator", lambda c: c.run("command", c.file("sep.csv", "time,value\n0,0\n1,1_0\n")), "1_0"),
    ("cmd-header-only", lambda c: c.run("command", c.file("hdr.csv", "time,value\r\n")), "has no rows"),
    ("cmd-one-column", lambda c: c.run("command", c.file("one.csv", "time,value\n0,0\n1\n")),
     "line 3: 1 value; expected 2"),
    ("cmd-three-columns", lambda c: c.run("command", c.file("three.csv", "0,0,1\n1,1,1\n")),
     "line 1: 3 values; expected 2"),
    ("cmd-decimal-comma-with-comma-separator", lambda c: c.run("command", c.file("dc.csv", "0,5,1,2\n")),
     "4 values; expected 2"),
    ("cmd-not-numeric", lambda c: c.run("command", c.file("nn.csv", "0,0\n1,abc\n")),
     "line 2: '1, abc' is not a time and a value"),
    ("cmd-second-header", lambda c: c.run("command", c.file("h2.csv", "t,v\n0,0\nt,v\n1,1\n")), "line 3:"),
    ("cmd-not-finite", lambda c: c.run("command", c.file("inf.csv", "0,0\n1,inf\n")), "is not finite"),
    ("cmd-time-backwards", lambda c: c.run("command", c.file("back.csv", "0,0\n2,1\n1,1\n")),
     "line 3: time 1 comes before the previous row's 2"),
    ("cmd-time-three-times", lambda c: c.run("command", c.file("tri.csv", "0,0\n1,0\n1,1\n1,2\n")),
     "given three times"),
    ("cmd-negative-time", lambda c: c.run("command", c.file("neg.csv", "-1,0\n1,1\n")), "is negative"),
    ("cmd-unknown-unit", lambda c: c.run("command", c.file("unit.csv", "time (min),angle (deg)\n0,0\n1,1\n")),
     "the time column is in 'min'; allowed: s, ms"),
    ("cmd-unknown-value-unit", lambda c: c.run("command", c.file("vunit.csv", "t [s];a [grad]\n0;0\n")),
     "the command column is in 'grad'; allowed: deg, mdeg, rad"),
    ("cmd-bad-utf16", lambda c: c.run("command", c.file("u16.csv", codecs.BOM_UTF16_LE + b"0\x00,\x00\x00\xd8")),
     "not valid UTF-16 text"),
    # ---------------------------------------------------------------- system packages and parameter sets
    ("ssp-not-a-zip", lambda c: c.run("small-step", fmus=str(Path(c.file("garbage/testbed.ssp", b"no zip")).parent)),
     "is not a valid SSP package"),
    ("ssp-no-ssd", lambda c: c.run("small-step", fmus=c.package(lambda n, d: None if n == "SystemStructure.ssd" else d)),
     "is not a valid SSP package"),
    ("ssp-broken-xml", lambda c: c.run("small-step", fmus=c.package(
        lambda n, d: d[:200] if n == "SystemStructure.ssd" else d)), "is not a valid SSP package"),
    ("ssp-missing-fmu", lambda c: c.run("small-step", fmus=c.package(
        lambda n, d: None if n == "resources/Backlash.fmu" else d)), "refers to resources/Backlash.fmu, which is not in"),
    ("ssp-absolute-source", lambda c: c.run("small-step", fmus=c.package(
        lambda n, d: d.replace(b'source="resources/Plant.fmu"', b'source="/tmp/Plant.fmu"')
        if n == "SystemStructure.ssd" else d)), "not a path inside the package"),
    ("ssp-dotdot-source", lambda c: c.run("small-step", fmus=c.package(
        lambda n, d: d.replace(b'source="resources/Plant.fmu"', b'source="resources/../../Plant.fmu"')
        if n == "SystemStructure.ssd" else d)), "not a path inside the package"),
    ("ssp-parameter-set-outside", lambda c: c.run("small-step", fmus=c.package(
        lambda n, d: d.replace(b'source="resources/Plant.ssv"', b'source="../Plant.ssv"')
        if n == "SystemStructure.ssd" else d)), "is not a path inside the package"),
    ("ssv-digit-separator", lambda c: c.run("small-step", fmus=c.ssv("RateLoop", 'name="k_rate">\n      <ssv:Real value="1.2"',
                                                                    'name="k_rate">\n      <ssv:Real value="1_2"')),
     "parameter 'k_rate' = '1_2' is not a number"),
    ("ssv-boolean-for-a-real", lambda c: c.run("small-step", fmus=c.ssv(
        "RateLoop", '<ssv:Real value="1.2" unit="1" />', '<ssv:Boolean value="true" />')),
     "parameter 'k_rate' is Real, but its value is an ssv:Boolean; allowed: ssv:Real"),
    ("ssv-value-in-another-unit", lambda c: c.run("small-step", fmus=c.ssv(
        "PositionController", '<ssv:Real value="0.024434609527920613" unit="rad/s" />',
        '<ssv:Real value="1.4" unit="rpm" />')), "parameter 'v_max' = 1.4 is given in 'rpm'; allowed: rad/s or deg/s"),
    ("ssv-not-a-number", lambda c: c.run("small-step", fmus=c.ssv("RateLoop", 'name="k_rate">\n      <ssv:Real value="1.2"',
                                                                    'name="k_rate">\n      <ssv:Real value="abc"')),
     "parameter 'k_rate' = 'abc' is not a number"),
    ("ssv-nan", lambda c: c.run("small-step", fmus=c.ssv("RateLoop", 'name="k_rate">\n      <ssv:Real value="1.2"',
                                                           'name="k_rate">\n      <ssv:Real value="nan"')),
     "parameter 'k_rate' = 'nan' is not finite"),
    ("ssv-out-of-range", lambda c: c.run("small-step", fmus=c.ssv("Backlash", '<ssv:Real value="0.05"',
                                                                    '<ssv:Real value="0.5"')),
     "countertorque_ratio = 0.5 1 is out of range; allowed: 0 to 0.15"),
    ("ssv-boolean-junk", lambda c: c.run("small-step", fmus=c.ssv("PositionController", '<ssv:Boolean value="true"',
                                                                    '<ssv:Boolean value="yes please"')),
     "'yes please' is not a Boolean; allowed: true, false"),
    ("ssv-integer-junk", lambda c: c.run("small-step", fmus=c.ssv("Plant", '<ssv:Integer value="40"',
                                                                    '<ssv:Integer value="forty"')),
     "'forty' is not an integer"),
    ("ssv-unknown-name", lambda c: c.run("small-step", fmus=c.ssv("RateLoop", 'name="k_rate"', 'name="k_rat"')),
     "names 'k_rat', which is neither a parameter nor an input of RateLoop"),
    ("ssv-parameter-twice", lambda c: c.run("small-step", fmus=c.ssv(
        "RateLoop", "</ssv:Parameters>",
        '<ssv:Parameter name="k_rate"><ssv:Real value="0.3" unit="1" /></ssv:Parameter></ssv:Parameters>')),
     "resources/RateLoop.ssv: parameter 'k_rate' is given twice, '1.2' and '0.3'; allowed: one value of each "
     "parameter in a set"),
    ("ssv-wrong-root", lambda c: c.run("small-step", fmus=c.package(
        lambda n, d: b"<?xml version='1.0'?><foo/>" if n == "resources/RateLoop.ssv" else d)),
     "resources/RateLoop.ssv: the root element is foo, not ssv:ParameterSet; allowed: an SSV parameter set"),
    ("ssp-corrupt-ssd", lambda c: c.run("small-step", fmus=_corrupt(c, "SystemStructure.ssd")),
     "testbed.ssp: its member SystemStructure.ssd is corrupt (Error -3 while decompressing data"),
    ("ssp-corrupt-parameter-set", lambda c: c.run("small-step", fmus=_corrupt(c, "resources/Plant.ssv")),
     "testbed.ssp: its member resources/Plant.ssv is corrupt"),
    ("ssp-corrupt-fmu", lambda c: c.run("small-step", fmus=_corrupt(c, "resources/Backlash.fmu")),
     "testbed.ssp: its member resources/Backlash.fmu is corrupt"),
    ("ssp-connection-to-nothing", lambda c: c.run("small-step", fmus=c.package(
        lambda n, d: d.replace(b'endElement="RateLoop" endConnector="rate_command"',
                               b'endElement="RateLop" endConnector="rate_command"') if n == "SystemStructure.ssd" else d)),
     "names the element 'RateLop', which is not a component of the system"),
    ("ssp-input-fed-twice", lambda c: c.run("small-step", fmus=c.package(
        lambda n, d: d.replace(b'<ssd:Connection startElement="Plant" startConnector="motor_rate" endElement="RateLoop" '
                               b'endConnector="rate_feedback" />',
                               b'<ssd:Connection startElement="Plant" startConnector="motor_rate" endElement="RateLoop" '
                               b'endConnector="rate_feedback" /><ssd:Connection startElement="Plant" startConnector='
                               b'"antenna_rate" endElement="RateLoop" endConnector="rate_feedback" />')
        if n == "SystemStructure.ssd" else d)),
     "the input RateLoop.rate_feedback is fed by two connections, from Plant.motor_rate and from Plant.antenna_rate"),
    ("ssp-connector-unit-undefined", lambda c: c.run("small-step", fmus=c.package(
        lambda n, d: d.replace(b'description="Encoder reading of the antenna position">\n            <ssc:Real unit="rad" />',
                               b'description="Encoder reading of the antenna position">\n            <ssc:Real unit="deg" />')
        if n == "SystemStructure.ssd" else d)),
     "the connection Plant.encoder_position (rad) -> PositionController.encoder_position (deg) joins connectors of "
     "different units, and the package defines no unit 'deg' to convert between them"),
    ("ssp-connector-units-of-other-dimensions", lambda c: c.run("small-step", fmus=c.package(
        lambda n, d: d.replace(b'description="Encoder reading of the antenna position">\n            <ssc:Real unit="rad" />',
                               b'description="Encoder reading of the antenna position">\n            <ssc:Real unit="s" />')
        .replace(b"</ssd:Units>", b'<ssc:Unit name="s"><ssc:BaseUnit s="1" /></ssc:Unit></ssd:Units>')
        if n == "SystemStructure.ssd" else d)),
     "PositionController.encoder_position (s) joins connectors of different dimensions (rad is rad, s is s)"),
    ("ssp-connection-boolean-mapping", lambda c: c.run("small-step", fmus=c.package(
        lambda n, d: d.replace(b'endElement="PositionController" endConnector="encoder_position" />',
                               b'endElement="PositionController" endConnector="encoder_position">'
                               b'<ssc:BooleanMappingTransformation /></ssd:Connection>')
        if n == "SystemStructure.ssd" else d)),
     "PositionController.encoder_position (rad) has an ssc:BooleanMappingTransformation, which maps Boolean values"),
    ("ssp-step-zero", lambda c: c.run("small-step", fmus=c.package(
        lambda n, d: d.replace(b'baseStepSize="0.005"', b'baseStepSize="0"') if n == "SystemStructure.ssd" else d)),
     "osp:FixedStepAlgorithm baseStepSize = '0' is not allowed; allowed: a finite number of seconds, more than 0"),
    ("ssp-step-nan", lambda c: c.run("small-step", fmus=c.package(
        lambda n, d: d.replace(b'baseStepSize="0.005"', b'baseStepSize="nan"') if n == "SystemStructure.ssd" else d)),
     "baseStepSize = 'nan' is not allowed"),
    ("ssp-step-text", lambda c: c.run("small-step", fmus=c.package(
        lambda n, d: d.replace(b'baseStepSize="0.005"', b'baseStepSize="5 ms"') if n == "SystemStructure.ssd" else d)),
     "baseStepSize = '5 ms' is not allowed"),
    ("ssp-two-components-of-one-name", lambda c: c.run("small-step", fmus=c.package(
        lambda n, d: d.replace(b'<ssd:Component name="PositionController"', b'<ssd:Component name="Plant"')
        if n == "SystemStructure.ssd" else d)), "two components are named 'Plant'"),
    ("ssp-stale-guid", lambda c: c.run("small-step", fmus=c.package(
        lambda n, d: d.replace(b'guid="', b'guid="0') if n == "SystemStructure.ssd" else d)),
     "the FMU is stale or was replaced; rebuild the package with 'testbed build'"),
    # ---------------------------------------------------------------- FMU files
    ("fmu-garbage", lambda c: c.run("small-step", fmus=c.package(
        lambda n, d: b"garbage" if n == "resources/RateLoop.fmu" else d)), "RateLoop: resources/RateLoop.fmu in the"
                                                                            " package is not a readable FMU"),
    ("fmu-truncated", lambda c: c.run("small-step", fmus=c.package(
        lambda n, d: d[:len(d) // 2] if n == "resources/Plant.fmu" else d)), "is not a readable FMU"),
    ("fmu-no-binary", lambda c: c.run("small-step", fmus=c.fmu("Backlash", lambda n, d: None if n.startswith(
        "binaries/linux64/") else d)), "Backlash: the binary of resources/Backlash.fmu in the package cannot be loaded"),
    ("fmu-broken-code", lambda c: c.run("small-step", fmus=c.fmu("Backlash", lambda n, d: d + b"\nraise_here(\n" if
                                                                    n.endswith("/backlash.py") else d)),
     "Backlash: resources/Backlash.fmu in the package cannot be instantiated: ImportError: the code of this FMU cannot "
     "be imported: SyntaxError"),
    ("fmu-validate-truncated", lambda c: ["--fmus", _truncated_fmus(c), "validate"], "not a readable FMU"),
    # ---------------------------------------------------------------- copies of a package
    ("derive-start-nan", lambda c: ("system", [str(c.ssp), str(c.tmp / "d.ssp"), "--start",
                                               "PositionController.position_command=nan"]), "is not finite"),
    ("derive-start-unknown-input", lambda c: ("system", [str(c.ssp), str(c.tmp / "d.ssp"), "--start",
                                                         "Plant.torque=1"]), "Plant has no input 'torque'; allowed"),
    ("derive-start-format", lambda c: ("system", [str(c.ssp), str(c.tmp / "d.ssp"), "--start", "0.02"]),
     "expected COMPONENT.INPUT=VALUE"),
    ("derive-existing-destination", lambda c: ("system", [str(c.ssp), c.file("exists.ssp", "keep me")]),
     "already exists; pass --force to overwrite it"),
    ("derive-onto-source", lambda c: ("system", [str(c.ssp), str(c.ssp), "--force"]), "is the source package itself"),
    ("derive-design-not-lqgdesign", lambda c: ("system", [str(c.fmus_dir / "testbed-lqg.ssp"), str(c.tmp / "d.ssp"),
                                                         "--design", "Plant.J_a=2"]),
     "--design takes LQGDesign values, not Plant"),
    ("derive-design-without-lqg", lambda c: ("system", [str(c.ssp), str(c.tmp / "d.ssp"), "--design",
                                                       "LQGDesign.design_wind_speed=1.3"]),
     "no design to change for LQGRateLoop: allowed: the designed FMUs of the package (none)"),
    ("derive-set-unknown", lambda c: ("system", [str(c.ssp), str(c.tmp / "d.ssp"), "--set", "Plant.kk=1"]),
     "unknown parameter 'kk' of Plant"),
    ("derive-destination-in-a-missing-folder", lambda c: ("system", [str(c.ssp), str(c.tmp / "nowhere" / "deeper" /
                                                                                "d.ssp")]),
     "/nowhere/deeper does not exist; allowed: a package file in an existing folder"),
    ("derive-destination-in-a-file", lambda c: ("system", [str(c.ssp), c.file("blocker", "x") + "/d.ssp"]),
     "blocker is a file, not a folder; allowed: a package file in an existing folder"),
    ("derive-destination-a-folder", lambda c: ("system", [str(c.ssp), str(Path(c.file("outside/keep.txt", "x")).parent),
                                                         "--force"]),
     "outside is a folder; allowed: a package file to write (e.g. "),
    ("derive-corrupt-fmu", lambda c: ("system", [str(Path(_corrupt(c, "resources/Plant.fmu")) / "testbed.ssp"),
                                                 str(c.tmp / "d.ssp")]),
     "testbed.ssp: its member resources/Plant.fmu is corrupt"),
    # ---------------------------------------------------------------- sweep specifications
    ("sweep-unknown-parameter", lambda c: ["--fmus", str(c.fmus_dir), "sweep", "--scenario", "small-step", "--grid",
                                           "RateLoop.kk=1,2", "--out", str(c.out), "--serial"], "'kk'"),
    ("sweep-grid-not-numbers", lambda c: ["--fmus", str(c.fmus_dir), "sweep", "--scenario", "small-step", "--grid",
                                          "RateLoop.k_rate=a,b", "--out", str(c.out), "--serial"], "k_rate"),
    ("sweep-grid-value-of-309-digits", lambda c: ["--fmus", str(c.fmus_dir), "sweep", c.file(
        "big.toml", 'scenario = "small-step"\n[grid]\n"RateLoop.k_rate" = [1' + "0" * 309 + "]\n"), "--out",
        str(c.out), "--serial"], "is not a number"),
    ("sweep-samples-of-400-digits", lambda c: ["--fmus", str(c.fmus_dir), "sweep", "--scenario", "small-step",
                                               "--random", "RateLoop.k_rate=1:2", "--samples", "1" * 400, "--out",
                                               str(c.out), "--serial"], "(an integer of 400 digits) is not allowed"),
    ("sweep-command-file-nul", lambda c: ["--fmus", str(c.fmus_dir), "sweep", c.file(
        "nul.toml", 'scenario = "command"\ncommand_file = "a\\u0000b"\n'), "--out", str(c.out), "--serial"],
     "holds a NUL character"),
    ("sweep-command-file-option-nul", lambda c: ["--fmus", str(c.fmus_dir), "sweep", "--scenario", "command",
                                                 "--command-file", "a\0b", "--grid", "RateLoop.k_rate=1,2", "--out",
                                                 str(c.out), "--serial"],
     "--command-file 'a\\x00b' holds a NUL character; allowed: a file name"),
    ("sweep-spec-nested-too-deep", lambda c: ["--fmus", str(c.fmus_dir), "sweep", c.file(
        "deep.toml", "stop_time = " + "[" * 3000 + "]" * 3000 + "\n"), "--out", str(c.out), "--serial"],
     "is nested too deep to be read"),
    ("sweep-stop-time-past-a-day", lambda c: ["--fmus", str(c.fmus_dir), "sweep", "--scenario", "small-step", "--grid",
                                              "RateLoop.k_rate=1,2", "--stop-time", "1e9", "--out", str(c.out),
                                              "--serial"], "allowed: 0.005 to 86400"),
    ("sweep-spec-missing", lambda c: ["--fmus", str(c.fmus_dir), "sweep", str(c.tmp / "none.toml"), "--out",
                                      str(c.out), "--serial"], "none.toml"),
    ("sweep-spec-not-toml", lambda c: ["--fmus", str(c.fmus_dir), "sweep", c.file("bad.toml", "name = [unclosed\n"),
                                       "--out", str(c.out), "--serial"], "bad.toml"),
    ("sweep-wind-gusts", lambda c: ["--fmus", str(c.fmus_dir), "sweep", "--scenario", "wind-gusts", "--grid",
                                    "PositionController.k_p=4,8", "--out", str(c.out), "--serial"],
     "scenario = 'wind-gusts' is not allowed in a sweep"),
    ("sweep-unknown-scenario", lambda c: ["--fmus", str(c.fmus_dir), "sweep", "--scenario", "huge-step", "--grid",
                                          "RateLoop.k_rate=1,2", "--out", str(c.out), "--serial"], "huge-step"),
    ("sweep-stop-time-off-the-step", lambda c: ["--fmus", str(c.fmus_dir), "sweep", "--scenario", "small-step", "--grid",
                                                "RateLoop.k_rate=1,2", "--stop-time", "0.0123", "--out", str(c.out),
                                                "--serial"],
     "--stop-time 0.0123 s must be a positive whole multiple of the 0.005 s step; allowed: 0.005 to 86400 s"),
    ("sweep-spec-stop-time-off-the-step", lambda c: ["--fmus", str(c.fmus_dir), "sweep", c.file(
        "off.toml", 'scenario = "small-step"\nstop_time = 0.0123\n[grid]\n"RateLoop.k_rate" = [1.0]\n'), "--out",
        str(c.out), "--serial"],
     "off.toml: stop_time = 0.0123 s must be a positive whole multiple of the 0.005 s step; allowed: 0.005 to 86400 s"),
    ("sweep-scheduler-empty", lambda c: ["--fmus", str(c.fmus_dir), "sweep", "--scenario", "small-step", "--grid",
                                         "RateLoop.k_rate=1,2", "--out", str(c.out), "--scheduler", ""],
     "--scheduler '' is not a Dask scheduler address; allowed: tcp://HOST:PORT"),
]


def _corrupt(c, member):
    """A folder with a testbed.ssp whose ``member`` keeps its name and sizes, its compressed data made
    invalid (a deflate block of the reserved type): reading it fails in zlib."""
    with zipfile.ZipFile(c.ssp) as z:
        info = z.getinfo(member)
    assert info.compress_type == zipfile.ZIP_DEFLATED
    data = bytearray(c.ssp.read_bytes())
    header = info.header_offset
    start = header + 30 + int.from_bytes(data[header + 26:header + 28], "little") + \
        int.from_bytes(data[header + 28:header + 30], "little")
    data[start:start + 8] = b"\xff" * 8
    return str(Path(c.file("corrupt/testbed.ssp", bytes(data))).parent)


def _truncated_fmus(c):
    folder = c.tmp / "trunc"
    folder.mkdir()
    for name in ("Plant", "RateLoop", "PositionController", "Backlash"):
        data = (c.fmus_dir / f"{name}.fmu").read_bytes()
        (folder / f"{name}.fmu").write_bytes(data[: len(data) // 3] if name == "RateLoop" else data)
    return str(folder)


@pytest.mark.parametrize("case, build, fragment", CASES, ids=[c[0] for c in CASES])
def test_bad_input_is_one_clear_line_and_changes_nothing(case, build, fragment, fmus_dir, ssp, tmp_path, capsys):
    ctx = Ctx(tmp_path, fmus_dir, ssp)
    ctx.out.mkdir()
    earlier = {"rate-offset-5.csv": SENTINEL, "rate-offset-5.json": "{}\n"}
    for name, text in earlier.items():
        (ctx.out / name).write_text(text)
    argv = build(ctx)
    if isinstance(argv, tuple):                 # another command than testbed
        code = system.main(argv[1])
    else:
        code = cli.main(argv)
    err = capsys.readouterr().err
    lines = [line for line in err.strip().splitlines() if not line.startswith("testbed: warning:")]
    assert code != 0, f"{case}: accepted"
    assert fragment in err, f"{case}: {err!r}"
    assert len(lines) == 1, f"{case}: more than one line: {err!r}"
    assert "Traceback" not in err
    # nothing the user had was touched, and no half-written file was left
    assert {p.name: p.read_text() for p in ctx.out.iterdir() if not p.name.startswith(".")} == earlier
    assert not list(ctx.out.glob(".*.part"))


def test_the_table_covers_every_kind_of_input():
    kinds = {case.split("-")[0] for case, _, _ in CASES}
    assert kinds == {"cli", "cmd", "ssp", "ssv", "fmu", "derive", "sweep"}
    assert len(CASES) >= 60
