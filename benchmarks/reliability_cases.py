"""The hostile cases of the reliability issue, run through the installed ``clutchjax``
command: for each, the exit status, the stderr lines and the time taken, and whether the
outcome is what it must be (exit 0 with the correct numbers, or exit 2 with one line; a
signal: 130 with one line).

    python benchmarks/reliability_cases.py            # writes benchmarks/results/reliability_cases.json
    python benchmarks/reliability_cases.py --round3   # issue 34's classes alone (reliability_cases_round3.json)

Every case here is also a test (tests/test_reliability.py, test_file_contents.py,
test_boundary.py, test_resume.py); this script shows them the way a user meets them.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import write_result  # noqa: E402

EXE = shutil.which("clutchjax") or "clutchjax"


def cli(*argv, cwd, timeout=600):
    t0 = time.perf_counter()
    proc = subprocess.run([EXE, *map(str, argv)], cwd=cwd, capture_output=True, text=True, timeout=timeout)
    return proc.returncode, proc.stdout, proc.stderr, time.perf_counter() - t0


def one_line_error(rc, err):
    return rc == 2 and err.count("\n") == 1 and "Traceback" not in err


def main():
    work = Path(tempfile.mkdtemp(prefix="clutchjax-hostile-"))
    cases = []
    only3 = "--round3" in sys.argv  # the round-3 classes alone (written to reliability_cases_round3.json)

    def record(name, ok, rc, err, seconds, note=""):
        line = err.strip().splitlines()[-1] if err.strip() else ""
        cases.append(
            {
                "case": name,
                "ok": bool(ok),
                "exit": rc,
                "stderr_last_line": line[:400],
                "stderr_lines": len(err.strip().splitlines()),
                "seconds": round(seconds, 2),
                "note": note,
            }
        )
        print(f"{'ok  ' if ok else 'FAIL'} {name}: exit {rc} in {seconds:.1f} s; {line[:160]}")

    def sweep_fw(*argv):
        rc, out, err, s = cli("sweep", "--no-thermal", *argv, "--json", cwd=work)
        return rc, ({r["speed_rpm"]: round(r["friction_work_J"]) for r in json.loads(out)} if rc == 0 else None), err, s

    if only3:
        return _finish(work, cases, lambda: round3(work, record), "reliability_cases_round3")

    # 1. resuming from another run
    sweep_fw("--speed-rpm", "1000:2000:500", "--chunk", "2", "--out", "e1")
    _, fresh, _, _ = sweep_fw("--speed-rpm", "5000:6000:500", "--chunk", "2")
    for flag in ("--force", "--resume"):
        rc, got, err, s = sweep_fw("--speed-rpm", "5000:6000:500", "--chunk", "2", "--out", "e1", flag)
        record(f"sweep 5000:6000:500 into a 1000:2000:500 folder {flag}", rc == 0 and got == fresh, rc, err, s, f"W_f {got} (fresh {fresh})")
    rc, _, err, s = cli("sweep", "--no-thermal", "--speed-rpm", "5000:6000:500", "--out", "e1", cwd=work)
    record("sweep into an existing folder without --force/--resume", one_line_error(rc, err), rc, err, s)

    # 2. damaged chunks
    rc, fresh, _, _ = sweep_fw("--speed-rpm", "5000:6000:500", "--chunk", "1", "--out", "e2")
    chunks = sorted((work / "e2" / "chunks").glob("chunk-*.npz"))
    for how in ("truncate -s 3000", "random bytes", "cp chunk 0 over chunk 2"):
        if how.startswith("truncate"):
            os.truncate(chunks[2], 3000)
        elif how == "random bytes":
            chunks[2].write_bytes(os.urandom(4000))
        else:
            shutil.copyfile(chunks[0], chunks[2])
        rc, got, err, s = sweep_fw("--speed-rpm", "5000:6000:500", "--chunk", "1", "--out", "e2", "--resume")
        record(
            f"chunk damaged ({how}), --resume",
            rc == 0 and got == fresh and "recomputing" in err,
            rc,
            err,
            s,
            [x for x in err.splitlines() if "recomputing" in x][0][:200],
        )
    (work / "o").mkdir()
    (work / "o" / "checkpoint.npz").write_bytes(os.urandom(4000))
    rc, _, err, s = cli("optimize", "--out", "o", "--steps", "1", "--knots", "4", "--no-plots", "--json", cwd=work, timeout=1200)
    record(
        "optimize with random bytes in checkpoint.npz",
        rc == 0 and "starting afresh" in err,
        rc,
        err,
        s,
        [x for x in err.splitlines() if "afresh" in x][0][:200],
    )

    # 3. sizes
    for argv in (
        ("sweep", "--no-thermal", "--speed-rpm", "5000:5500:500", "--chunk", "1000000", "--json"),
        ("sweep", "--speed-rpm", "1:12000:1e-6"),
        ("sensitivity", "--samples", "1000000000"),
        ("simulate", "--n-radial", "20001", "--n-axial", "20001"),
        ("simulate", "--thermal-dt", "1e-12"),
    ):
        rc, out, err, s = cli(*argv, cwd=work)
        ok = (rc == 0 and "chunk 1/1" in err) if "1000000" in argv else one_line_error(rc, err)
        record(" ".join(argv), ok and s < 60, rc, err, s)

    # 4. file contents
    files = {
        "deep.json": '{"engine": ' + "[" * 100000 + "]" * 100000 + "}",
        "deep.toml": "[engine]\nspeed_rpm = " + "[" * 5000 + "]" * 5000 + "\n",
        "bigint.json": '{"engine": {"speed_rpm": ' + "9" * 5000 + "}}",
        "dup.json": '{"engine": {"speed_rpm": 6000, "speed_rpm": 3000}}',
    }
    for name, text in files.items():
        (work / name).write_text(text)
        rc, _, err, s = cli("simulate", "--no-thermal", "--params", name, cwd=work)
        record(f"parameter file {name}", one_line_error(rc, err), rc, err, s)
    (work / "big_profile.json").write_text('{"family": "linear", "rate_Pa_s": ' + "9" * 400 + "}")
    (work / "far_profile.json").write_text('{"family": "tabulated", "times_s": [-1e308, 1e308], "pressures_Pa": [0, 1e6]}')
    for name in ("big_profile.json", "far_profile.json"):
        rc, _, err, s = cli("simulate", "--no-thermal", "--profile", name, cwd=work)
        record(f"profile file {name}", one_line_error(rc, err), rc, err, s)

    # 5. signals
    for after in (1.0, 4.0, 5.0):
        t0 = time.perf_counter()
        proc = subprocess.Popen([EXE, "simulate", "--t-end", "3", "--json"], cwd=work, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        time.sleep(after)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=120)
        record(
            f"SIGINT after {after:g} s of simulate --t-end 3",
            proc.returncode == 130 and err.strip() == "clutchjax: interrupted" and not out,
            proc.returncode,
            err,
            time.perf_counter() - t0,
        )
    t0 = time.perf_counter()
    proc = subprocess.Popen([EXE, "params"], cwd=work, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()
    _, err = proc.communicate(timeout=60)
    record(
        "clutchjax params into a closed pipe", err == b"" and proc.returncode in (0, -signal.SIGPIPE), proc.returncode, err.decode(), time.perf_counter() - t0
    )

    # 6. smaller
    rc, _, err, s = cli("simulate", "--dt", "6e-4", cwd=work)
    record("simulate --dt 6e-4", one_line_error(rc, err) and "--dt" in err, rc, err, s)
    (work / "stiff.toml").write_text("[shafts]\noutput_stiffness_Nm_rad = 1e8\n")
    rc, out, err, s = cli("sweep", "--no-thermal", "--speed-rpm", "6000:6000:1", "--params", "stiff.toml", "--json", cwd=work)
    record("sweep with a valid stiffness of 1e8", rc == 0 and json.loads(out)[0]["locked"] and "chosen" in err, rc, err, s)
    (work / "pairs.toml").write_text("[clutch]\nn_pairs = 2.5\n")
    rc, _, err, s = cli("simulate", "--no-thermal", "--params", "pairs.toml", cwd=work)
    record("n_pairs = 2.5 without the thermal field", one_line_error(rc, err), rc, err, s)
    rc, _, err, s = cli("sweep", "--no-thermal", "--speed-rpm", "6000:6000:1", "--out", "m", cwd=work)
    mode = oct((work / "m" / "sweep.csv").stat().st_mode & 0o777)
    umask = os.umask(0)
    os.umask(umask)
    record(f"output file mode under umask {umask:03o}", mode == oct(0o666 & ~umask), rc, err, s, f"sweep.csv mode {mode}")

    return _finish(work, cases, lambda: round3(work, record), "reliability_cases")


def _finish(work, cases, last, name):
    last()
    shutil.rmtree(work, ignore_errors=True)
    bad = [c["case"] for c in cases if not c["ok"]]
    print(f"{len(cases) - len(bad)} of {len(cases)} cases as they must be" + (f"; not: {bad}" if bad else ""))
    print(f"wrote {write_result(name, {'cases': cases, 'all_ok': not bad})}")
    return 1 if bad else 0


# The readers of round 3, each as a command line that reads one file: {reader: (argv before
# the file, argv after it, a valid file's name and text)}.
READERS = {
    "parameter file": (("simulate", "--no-thermal", "--params"), (), "p.toml", "[clutch]\nmu_static = 0.3\n"),
    "profile file": (("simulate", "--no-thermal", "--profile"), (), "r.json", None),
    "controller file": (("simulate", "--no-thermal", "--controller"), (), "c.json", None),
    "state file": (("simulate", "--no-thermal", "--initial-state"), (), "s.npz", None),
    "schedule file": (("cycle", "--no-thermal", "--schedule"), (), "sch.toml", '[[phase]]\nkind = "engage"\nduration_s = 1.5\nstrategy = "sigmoid"\n'),
    "targets file": (
        ("calibrate", "--free", "clutch.mu_coulomb", "--targets"),
        (),
        "t.toml",
        '[[case]]\nstrategy = "sigmoid"\n[case.targets]\nfriction_work_J = { value = 1.1e5, sigma = 1.5e3 }\n',
    ),
    "uncertainty file": (("optimize", "--controller", "slip-pi", "--robust", "--uncertainty"), (), "u.toml", None),
    "ranges file": (("sensitivity", "--samples", "8", "--ranges"), (), "ra.toml", '[ranges]\n"clutch.mu_static" = { rel = 0.1 }\n'),
    "posterior file": (("sweep", "--no-thermal", "--speed-rpm", "4000:5000:1000", "--posterior"), (), "post.json", None),
    "run folder": (("plot",), ("jerk_rad_s3",), "run", None),
}


def _valid_files(work):
    """The files of :data:`READERS` that take a command to write (profile, controller, state,
    posterior, run folder) or come with the package (uncertainty)."""
    import clutchjax as cj
    from clutchjax.studies.uncertainty import DEFAULT_FILE

    cj.save_profile(cj.strategy("linear"), work / "r.json")
    (work / "u.toml").write_text(DEFAULT_FILE.read_text())
    env = dict(os.environ, CLUTCHJAX_NO_CACHE="")
    subprocess.run([EXE, "simulate", "--no-thermal", "--t-end", "0.05", "--save-state", "s.npz", "--out", "run"], cwd=work, capture_output=True, env=env, check=True)
    subprocess.run(
        [EXE, "optimize", "--controller", "slip-pi", "--steps", "1", "--out", "ctl", "--no-plots"], cwd=work, capture_output=True, env=env, check=True, timeout=1200
    )
    shutil.copyfile(next((work / "ctl").glob("controller_*.json")), work / "c.json")
    targets = work / "fit_t.toml"
    targets.write_text(
        '[[case]]\nstrategy = "sigmoid"\nspeed_rpm = 5000\n[case.targets]\nfriction_work_J = { value = 1.1e5, sigma = 1.5e3 }\nengagement_time_s = { value = 0.98, rel_sigma = 0.01 }\n'
    )
    subprocess.run(
        [EXE, "calibrate", "--targets", "fit_t.toml", "--free", "clutch.mu_coulomb", "--steps", "2", "--lm", "0", "--out", "fit"],
        cwd=work,
        capture_output=True,
        env=env,
        check=True,
        timeout=1200,
    )
    shutil.copyfile(work / "fit" / "posterior.json", work / "post.json")


def round3(work, record):
    """Issue 34's classes: every reader given a FIFO, a device, a folder, a loop of links, an
    oversized, empty, non-UTF-8, deeply nested and huge-integer file; every writer a device,
    a FIFO, a folder, an overlong name and a folder that takes nothing; bounds before work;
    values that cannot be integrated; identities that cover the files a run reads. Each
    refusal must be exit 2 with one line; each resumed run after a changed file the fresh
    run's numbers."""
    import stat as st

    work = work / "r3"
    work.mkdir()
    _valid_files(work)

    def refused(name, *argv, must=None):
        rc, _, err, s = cli(*argv, cwd=work)
        record(name, one_line_error(rc, err) and (must is None or must in err) and s < 120, rc, err, s)

    os.mkfifo(work / "fifo")
    os.symlink("loop_b", work / "loop_a")
    os.symlink("loop_a", work / "loop_b")
    (work / "folder").mkdir()
    with open(work / "big.toml", "wb") as fh:
        fh.truncate(3 * 2**30)  # sparse: refused by its size
    (work / "empty.toml").write_text("")
    (work / "latin.toml").write_bytes(b"[clutch]\nnote = '\xe9'\n")
    (work / "deep.json").write_text("[" * 100000 + "]" * 100000)
    (work / "bigint.json").write_text('{"x": ' + "9" * 5000 + "}")
    os.mknod(work / "null", st.S_IFCHR | 0o666, os.makedev(1, 3))  # a device node of our own (/dev/null's numbers)
    for reader, (before, after, good, text) in READERS.items():
        if text is not None:
            (work / good).write_text(text)
        bads = {"a FIFO": "fifo", "/dev/zero": "/dev/zero", "a loop of symbolic links": "loop_a", "a missing file": "missing.toml"}
        if reader != "run folder":
            bads |= {"a folder": "folder", "a sparse 3 GiB file": "big.toml", "an empty file": "empty.toml", "deep nesting": "deep.json", "a 5000-digit integer": "bigint.json"}
            if good.endswith(".toml"):
                bads["Latin-1 text"] = "latin.toml"
        for what, path in bads.items():
            refused(f"{reader}: {what}", *before, path, *after)
        refused(f"{reader}: a name that is not UTF-8", *before, os.fsdecode(b"caf\xe9"), *after, must="not UTF-8")

    # writers: --save-state, --png and the --out folders
    long = "x" * 300 + ".npz"
    for what, path in (("a device node", "null"), ("a FIFO", "fifo"), ("a folder", "folder"), ("a 300-character name", long), ("a missing folder", "no/such/s.npz")):
        refused(f"simulate --save-state into {what}", "simulate", "--no-thermal", "--t-end", "0.01", "--save-state", path)
        refused(f"plot --png into {what}", "plot", "run", "jerk_rad_s3", "--png", path.replace(".npz", ".png"))
    record("the device node is still a device", st.S_ISCHR((work / "null").stat().st_mode), 0, "", 0)
    for command in (("sweep", "--speed-rpm", "4000:5000:1000"), ("simulate", "--no-thermal"), ("cycle", "--no-thermal"), ("optimize", "--steps", "1"), ("calibrate", "--steps", "1")):
        for what, path in (("/sys", "/sys/clutchjax-out"), ("/proc", "/proc/clutchjax-out"), ("a file", "p.toml"), ("a 300-character name", "y" * 300)):
            refused(f"{command[0]} --out under {what}", *command, "--out", path)

    # bounds before work
    # 13 conversions of 3000 s each, every phase within its own bound: 39,000 s of driveline steps
    conversion = '[[phase]]\nkind = "engage"\nduration_s = 1.5\nstrategy = "sigmoid"\n[[phase]]\nkind = "hold"\nduration_s = 2998\n[[phase]]\nkind = "release"\nduration_s = 0.5\n'
    (work / "long.toml").write_text(conversion * 13)
    refused("a schedule of 13 conversions of 3000 s (39,000 s powered)", "cycle", "--schedule", "long.toml", must="the limit is 36000 s")
    case = '[[case]]\nstrategy = "sigmoid"\n[case.targets]\nfriction_work_J = { value = 1.1e5, sigma = 1.5e3 }\n'
    (work / "many.toml").write_text(case * 100000)
    refused("a targets file of 1e5 cases", "calibrate", "--targets", "many.toml", "--free", "clutch.mu_coulomb", must="256")
    (work / "digits.toml").write_text(case.replace("1.1e5", "1" + "0" * 400))
    refused("a targets value of 400 digits", "calibrate", "--targets", "digits.toml", "--free", "clutch.mu_coulomb")
    (work / "u_r2.toml").write_text((work / "u.toml").read_text() + '\n[[parameter]]\npath = "clutch.radius_inner_m"\nspread = 0.9\n')
    refused("an uncertainty file whose r1 samples cross r2", "optimize", "--controller", "slip-pi", "--robust", "--uncertainty", "u_r2.toml", "--steps", "1")
    refused("a robust study of 1e9 Monte Carlo samples", "optimize", "--controller", "slip-pi", "--robust", "--mc-samples", "1000000000")
    for family, field in (("monotone", "increments"), ("bernstein", "coefficients")):
        (work / f"{family}.json").write_text(json.dumps({"format": "clutchjax-profile/1", "family": family, field: [1e308, 1e308, 0.1], "t_span_s": 1.0}))
        refused(f"{family} {field} of 1e308", "simulate", "--no-thermal", "--profile", f"{family}.json")

    # identities: a changed file is named, and the run starts afresh with the fresh numbers
    def fresh_and_resumed(name, argv, edit, key):
        rc0, out0, _, _ = cli(*argv, "--out", f"id-{key}", "--json", cwd=work, timeout=1200)
        edit()
        rc1, fresh, _, _ = cli(*argv, "--out", f"id-{key}-fresh", "--json", cwd=work, timeout=1200)
        resume = ("--resume",) if argv[0] in ("sweep", "cycle", "sensitivity") else ()
        rc, out, err, s = cli(*argv, "--out", f"id-{key}", *resume, "--json", cwd=work, timeout=1200)
        strip = lambda text: _numbers(json.loads(text)) if text.strip() else None  # noqa: E731
        ok = rc0 == rc1 == rc == 0 and "has changed" in err and "starting afresh" in err and strip(out) == strip(fresh)
        record(name, ok, rc, err, s, [x for x in err.splitlines() if "has changed" in x][:1] and [x for x in err.splitlines() if "has changed" in x][0][:200])

    import clutchjax as cj

    cj.save_profile(cj.strategy("linear"), work / "id.json")
    fresh_and_resumed(
        "sweep --resume after its profile file changed family", ("sweep", "--no-thermal", "--speed-rpm", "4000:5000:1000", "--profile", "id.json"),
        lambda: cj.save_profile(cj.strategy("quartic"), work / "id.json"), "sweep"
    )
    (work / "id_t.toml").write_text('[[case]]\nprofile = "id_case.json"\nspeed_rpm = 5000\n[case.targets]\nfriction_work_J = { value = 1.1e5, sigma = 1.5e3 }\nengagement_time_s = { value = 0.98, rel_sigma = 0.01 }\n')
    cj.save_profile(cj.strategy("linear"), work / "id_case.json")
    fresh_and_resumed(
        "calibrate after the profile its targets name changed linear -> quartic",
        ("calibrate", "--targets", "id_t.toml", "--free", "clutch.mu_coulomb", "--steps", "20", "--lm", "0"),
        lambda: cj.save_profile(cj.strategy("quartic"), work / "id_case.json"),
        "calibrate",
    )
    (work / "id_s.toml").write_text('[[phase]]\nkind = "engage"\nduration_s = 1.5\nprofile = "id_ph.json"\n[[phase]]\nkind = "release"\nduration_s = 0.5\n[[phase]]\nkind = "coast"\nduration_s = 5\n')
    cj.save_profile(cj.strategy("linear"), work / "id_ph.json")
    fresh_and_resumed(
        "cycle --resume after the profile its schedule names changed",
        ("cycle", "--no-thermal", "--schedule", "id_s.toml"),
        lambda: cj.save_profile(cj.strategy("quartic"), work / "id_ph.json"),
        "cycle",
    )


_VOLATILE = ("compile_time_s", "run_time_s", "wall_s", "out", "files", "profile_file", "params_file", "posterior_file", "created_utc", "elapsed_s")


def _numbers(x):
    """The numbers of a command's JSON, without its times and paths."""
    if isinstance(x, dict):
        return {k: _numbers(v) for k, v in x.items() if k not in _VOLATILE and not k.endswith("wall_s")}
    if isinstance(x, list):
        return [_numbers(v) for v in x]
    return x


if __name__ == "__main__":
    sys.exit(main())
