"""Fuzzing the loaders (issue 9, part 8): mutated URDF, robot.yaml and CSV files must
give a clean result or a ParallelDynError, never another exception, a crash, a hang
or a blow-up of memory.

2,400 inputs (800 of each kind) are derived from the library's own files by 1 to 3
random text mutations each (a number replaced by nan, inf, 1e400, 1.0.0, " 2 ", a
span deleted or duplicated, a line swapped, tags, quotes, aliases, keys, byte-order
marks or control characters inserted, the file truncated). They run in ONE child
process (not one per input) under an address-space limit, so that a segfault or a
runaway allocation is a test failure naming the input rather than a crashed test
run; each input must finish within a time budget. The mutations are seeded: every
run feeds the same inputs.
"""
from __future__ import annotations

import json
import os
import random
import re
import subprocess
import sys
import time
from pathlib import Path

#: Inputs per kind, and the budgets.
PER_KIND = 800
SECONDS_PER_INPUT = 3.0
ADDRESS_SPACE_GB = 6

NUMBERS = ["nan", "inf", "-inf", "1e400", "-1e400", "-1", "0", "1e308", "-1e308", "1.0.0", " 2 ",
           "0x10", "1_0", "", "-0", "1e-400", "9" * 400, "+", "e5", ".", "1e", "infinity",
           "NaN", "2,5", "\u0661", "1e30", "-0.0001"]
URDF_TOKENS = ["<", ">", "</link>", "</joint>", "<link name=\"base\"/>", "<joint name=\"A1\" "
               "type=\"revolute\"><parent link=\"base\"/><child link=\"base\"/></joint>",
               "<mimic joint=\"A1\"/>", "<axis xyz=\"0 0 0\"/>", "\"", "'", "&", "&amp;", "<!--",
               "-->", "<inertial>", "</inertial>", "<mass value=\"-3\"/>", "\x00", "\ufeff",
               "<!DOCTYPE x [<!ENTITY a \"aaaaaaaaaa\">]>", "&a;", "type=\"planar\"",
               "type=\"floating\"", "type=\"spherical\"", "<origin xyz=\"1 2\"/>", "\t"]
YAML_TOKENS = [":", "- ", "[", "]", "{", "}", "&a ", "*a", "<<: *a", "!!python/object:os.system",
               "!!binary", "? ", "|", ">", "'", "\"", "\t", "\ufeff", "\x00", "null", "~", "true",
               "1e400", ".nan", ".inf", "-.inf", "[[[[[[[[[[", "redundant: [A1]\n",
               "  non_redundant: [A1, A1]\n", "schema: 2\n", "loops: 3\n", "%YAML 1.1\n",
               "---\n", "...\n", "a: &a [x, x, x, x, x, x, x, x, x, x]\nb: &b [*a, *a, *a, *a, *a, "
               "*a, *a, *a, *a, *a]\nc: [*b, *b, *b, *b, *b, *b, *b, *b, *b, *b]\n"]
CSV_TOKENS = [",", ",,", "\n", "\r", "\r\n", "\"", "t", "x", "vx", "ay", "nan", "inf", "1e400",
              "\ufeff", "\x00", " ", "-", "e", "t,t", "\n\n\n", "1,2,3,4,5,6,7,8,9"]


def mutate(text: str, rng: random.Random, tokens: list[str]) -> str:
    """1 to 3 random text mutations of ``text``."""
    for _ in range(rng.randint(1, 3)):
        op = rng.randrange(8)
        n = len(text)
        if op == 0:  # a number becomes a weird one
            nums = list(re.finditer(r"-?\d+(?:\.\d*)?(?:[eE][+-]?\d+)?", text))
            if nums:
                m = rng.choice(nums)
                text = text[:m.start()] + rng.choice(NUMBERS) + text[m.end():]
        elif op == 1 and n:  # delete a span
            i = rng.randrange(n)
            text = text[:i] + text[i + rng.randint(1, 40):]
        elif op == 2:  # insert a token
            i = rng.randrange(n + 1)
            text = text[:i] + rng.choice(tokens) + text[i:]
        elif op == 3:  # duplicate a line
            lines = text.split("\n")
            k = rng.randrange(len(lines))
            lines.insert(k, lines[k])
            text = "\n".join(lines)
        elif op == 4:  # swap two lines
            lines = text.split("\n")
            i, j = rng.randrange(len(lines)), rng.randrange(len(lines))
            lines[i], lines[j] = lines[j], lines[i]
            text = "\n".join(lines)
        elif op == 5 and n:  # truncate
            text = text[:rng.randrange(n)]
        elif op == 6 and n:  # one character replaced
            i = rng.randrange(n)
            text = text[:i] + chr(rng.choice([0, 9, 10, 13, 34, 39, 58, 60, 62, 0xFEFF, 0x661,
                                              rng.randrange(32, 127)])) + text[i + 1:]
        else:  # a quoted name replaced by another name of the file, or garbage
            names = re.findall(r'"([A-Za-z_][\w]*)"', text) or re.findall(r"\b([A-Z]\d)\b", text)
            if names:
                old = rng.choice(names)
                new = rng.choice(names + ["", "nosuch", "A1" * 50])
                text = text.replace(old, new, 1)
    return text


def run_fuzz(work: Path, per_kind: int = PER_KIND, seed: int = 9) -> dict:
    """Feed mutated inputs to the loaders in this process; a summary of the outcomes."""
    import shutil

    from parallel_dyn.errors import ParallelDynError
    from parallel_dyn.importers.native import load_robot, robots_dir
    from parallel_dyn.simulation.torques import load_torques_csv
    from parallel_dyn.trajectories.base import load_trajectory_csv, reference_spiral

    rng = random.Random(seed)
    base = robots_dir() / "3rrr"
    urdf0 = (base / "robot.urdf").read_text()
    yaml0 = (base / "robot.yaml").read_text()
    robot = load_robot(base)
    header, table = reference_spiral(6).to_csv_rows()
    csv0 = ",".join(header) + "\n" + "\n".join(",".join(repr(float(v)) for v in row) for row in table)
    torques0 = "t,A1,A2\n" + "\n".join(f"{0.1 * k!r},{0.01 * k!r},{-0.02 * k!r}" for k in range(6))
    folder = work / "robot"
    shutil.copytree(base, folder)
    counts = {"ok": 0, "refused": 0}
    failures, slow, worst = [], [], 0.0

    def attempt(kind: str, index: int, fn, text: str):
        nonlocal worst
        start = time.process_time()  # CPU time of this (single-threaded) process, not wall clock
        try:
            fn()
            counts["ok"] += 1
        except ParallelDynError:
            counts["refused"] += 1
        except Exception as exc:  # noqa: BLE001 - this is what the fuzz test looks for
            failures.append({"kind": kind, "index": index, "error": f"{type(exc).__name__}: {exc}"[:300],
                             "input": text})
        took = time.process_time() - start
        worst = max(worst, took)
        if took > SECONDS_PER_INPUT:
            slow.append({"kind": kind, "index": index, "seconds": took, "input": text})

    csv_path, torques_path = work / "traj.csv", work / "torques.csv"
    for i in range(per_kind):
        text = mutate(urdf0, rng, URDF_TOKENS)
        (folder / "robot.urdf").write_text(text, encoding="utf-8", errors="surrogatepass")
        (folder / "robot.yaml").write_text(yaml0)
        attempt("urdf", i, lambda: load_robot(folder), text)
        text = mutate(yaml0, rng, YAML_TOKENS)
        (folder / "robot.urdf").write_text(urdf0)
        (folder / "robot.yaml").write_text(text, encoding="utf-8", errors="surrogatepass")
        attempt("yaml", i, lambda: load_robot(folder), text)
        if i % 2:
            text = mutate(csv0, rng, CSV_TOKENS)
            csv_path.write_text(text, encoding="utf-8", errors="surrogatepass")
            attempt("csv", i, lambda: load_trajectory_csv(csv_path, robot=robot), text)
        else:
            text = mutate(torques0, rng, CSV_TOKENS)
            torques_path.write_text(text, encoding="utf-8", errors="surrogatepass")
            attempt("csv", i, lambda: load_torques_csv(torques_path, robot), text)
    return {"inputs": 3 * per_kind, **counts, "failures": failures, "slow": slow,
            "worst_seconds": worst}


def _limit_memory():  # in the child, before it runs
    import resource
    limit = ADDRESS_SPACE_GB * 1024**3
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))


def test_mutated_inputs_give_a_result_or_a_library_error(tmp_path):
    tests = Path(__file__).resolve().parent
    code = (f"import json, sys; sys.path.insert(0, {str(tests)!r}); from pathlib import Path; "
            f"from test_fuzz import run_fuzz; "
            f"print(json.dumps(run_fuzz(Path({str(tmp_path)!r}))))")
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", PARALLEL_DYN_THREADS="1")
    start = time.monotonic()
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=1800,
                       preexec_fn=_limit_memory if os.name == "posix" else None, env=env)
    took = time.monotonic() - start
    assert r.returncode == 0, (f"the fuzzing process died with status {r.returncode} after "
                               f"{took:.0f} s (a crash or the {ADDRESS_SPACE_GB} GB limit); the "
                               f"last input is in {tmp_path}: {r.stderr[-2000:]}")
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    assert summary["inputs"] >= 2000
    assert not summary["failures"], json.dumps(summary["failures"][:5], indent=1)
    assert not summary["slow"], json.dumps(summary["slow"][:3], indent=1)
    # the mutations do reach both outcomes: many inputs refused, some still valid
    assert summary["refused"] > 0.3 * summary["inputs"] and summary["ok"] > 0.05 * summary["inputs"]
