#!/usr/bin/env python3
"""The dashboard page in a real browser: headless Chromium against a short
real `desac train`, then against `desac dashboard --runs` with the finished run,
then as a saved page whose server is gone, then against a `desac learner` fed by
a replay server and an actor, whose status it shows as `desac status --json` says.

    tests/dashboard_browser_test.py DESAC_BINARY [--screenshot OUT.png]

Checks that the page renders without errors, that each curve has as many
points as the API's rows, that the status values shown are the API's (the
status field list), and that a page that cannot reach its server says so.
Exits 1 on the first failed check, naming it.
"""
import argparse
import decimal
import html.parser
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import urllib.request

CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--window-size=1400,1000"]
# The page's curves that have a metrics-row field for every training row.
CHARTS = ["recent_return_mean", "recent_detection_rate", "critic_loss", "actor_loss", "alpha",
          "epistemic_mean", "aleatoric_mean", "updates_per_second"]
EVAL_CHARTS = {"recent_return_mean", "recent_detection_rate"}
# A hung Chromium's limit, not its time: a render takes 3-10 s, 4 s of it
# virtual; a loaded 2-core machine has taken over 100 s to start one.
CHROMIUM_CAP_S = 300


def fail(what):
    print(f"dashboard_browser_test: FAILED: {what}", file=sys.stderr)
    sys.exit(1)


def check(ok, what):
    if not ok:
        fail(what)


def wait_for(ready, what, seconds=60):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        value = ready()
        if value:
            return value
        time.sleep(0.1)
    fail(f"timed out waiting for {what}")


def get(port, path):
    with urllib.request.urlopen(f"http://127.0.0.1:{port}{path}", timeout=10) as r:
        return r.read().decode()


class Page(html.parser.HTMLParser):
    """What the test reads off the rendered DOM."""

    def __init__(self, text):
        super().__init__()
        self.charts, self.cells, self.options, self.maps, self.series = {}, {}, [], {}, {}
        self.body, self.connection_class, self.connection_text, self.errors = {}, None, "", ""
        # Per table id, its fields' values; per curve, its caption's value and each series' point count.
        self.tables, self.captions, self.lines = {}, {}, {}
        self._in, self._table, self._figure = None, None, None
        self.feed(text)

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "body":
            self.body = a
        elif tag == "figure" and a.get("id") in ("paths", "epistemic", "aleatoric"):
            self.maps[a["id"]] = int(a.get("data-paths", a.get("data-cells", -1)))
        elif tag == "figure" and "data-key" in a:
            self._figure = a["data-key"]
            self.charts[a["data-key"]] = (int(a.get("data-points", -1)), int(a.get("data-evals", -1)))
            self.series[a["data-key"]] = int(a.get("data-series", -1))
            self.captions[self._figure], self.lines[self._figure] = "", []
        elif tag == "span" and self._figure is not None:
            self._in = "caption"
        elif tag == "polyline" and self._figure is not None:
            self.lines[self._figure].append(len(a.get("points", "").split()))
        elif tag == "table":
            self._table = a.get("id")
        elif tag == "td" and "data-field" in a:
            self.cells.setdefault(a["data-field"], json.loads(a["data-value"]))
            self.tables.setdefault(self._table, {})[a["data-field"]] = json.loads(a["data-value"])
        elif tag == "span" and a.get("id") == "connection":
            self.connection_class, self._in = a.get("class", ""), "connection"
        elif tag == "pre" and a.get("id") == "errors":
            self._in = "errors"
        elif tag == "option":
            self.options.append(a.get("value"))

    def handle_endtag(self, tag):
        if tag in ("span", "pre"):
            self._in = None
        elif tag == "figure":
            self._figure = None
        elif tag == "table":
            self._table = None

    def handle_data(self, data):
        if self._in == "caption":
            self.captions[self._figure] += data
        elif self._in == "connection":
            self.connection_text += data
        elif self._in == "errors":
            self.errors += data


def chromium(url, work, extra):
    """The DOM after the page ran for a few seconds of virtual time, and what Chromium logged."""
    # A fresh profile each time: a second Chromium on the profile of one still exiting can wait on its lock.
    profile = tempfile.mkdtemp(prefix="profile-", dir=work)
    result = subprocess.run(["chromium", *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "--virtual-time-budget=4000",
                             "--enable-logging=stderr", "--v=0", *extra, url],
                            capture_output=True, text=True, timeout=CHROMIUM_CAP_S)
    check(result.returncode == 0, f"chromium exit {result.returncode}: {result.stderr[-2000:]}")
    # Only the page's own console messages count, not Chromium's about its sandbox or D-Bus.
    console = [l for l in result.stderr.splitlines() if "CONSOLE" in l and "ERR_CONNECTION_REFUSED" not in l]
    return result.stdout, console


def rows_of(metrics_jsonl, count):
    with open(metrics_jsonl) as f:
        rows = [json.loads(l) for l in f if l.strip().endswith("}")]
    return rows[:count]


def js_text(value):
    """A number as the page's show() writes it: six significant digits, then JavaScript's shortest form."""
    if isinstance(value, bool):
        return "yes" if value else "no"
    if float(value).is_integer():
        return str(int(value))
    rounded = float(f"{value:.6g}")
    if 1e-7 <= abs(rounded) < 1e21:  # where JavaScript writes no exponent
        return format(decimal.Decimal(repr(rounded)), "f")
    return repr(rounded).replace("e-0", "e-").replace("e+0", "e+")


def check_curves(page, rows, what):
    training = [r for r in rows if r.get("kind") != "eval"]
    evals = [r for r in rows if r.get("kind") == "eval"]
    print(f"{what}: {len(training)} training rows, {len(evals)} evaluations; the page's curves: {page.charts}")
    for key in CHARTS:
        check(key in page.charts, f"{what}: no curve of {key}")
        points, marks = page.charts[key]
        check(points == len(training), f"{what}: {key} has {points} points, the API {len(training)} rows")
        check(page.lines[key] == [len(training)], f"{what}: {key} draws lines of {page.lines[key]} points")
        # The caption's value is the newest row's, the field the curve is named for.
        newest = js_text(training[-1][key])
        check(page.captions[key] == newest, f"{what}: {key}'s caption says {page.captions[key]}, its last row {newest}")
        if key in EVAL_CHARTS:
            check(marks == len(evals), f"{what}: {key} marks {marks} evaluations, the API {len(evals)}")


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("desac")
    p.add_argument("--screenshot", help="also write the live page's screenshot here (PNG)")
    args = p.parse_args()
    if shutil.which("chromium") is None:
        fail("no chromium: scripts/install-deps.sh --test-tools installs Debian's")
    work = tempfile.mkdtemp(prefix="desac-dashboard-")
    runs = os.path.join(work, "runs")
    out = os.path.join(runs, "live")
    config = os.path.join(work, "config.json")
    with open(config, "w") as f:
        json.dump({"log_every": 25, "eval_every": 100, "eval_episodes_periodic": 10, "eval_episodes": 10,
                   "warmup_steps": 1000, "min_replay_size": 1000, "checkpoint_every": 100}, f)
    log = open(os.path.join(work, "train.log"), "w")
    train = subprocess.Popen([args.desac, "train", "--config", config, "--updates", "1000000", "--seed", "1",
                              "--out", out, "--dashboard-listen", "127.0.0.1:0"], stdout=log, stderr=subprocess.STDOUT)
    try:
        def port_in_log():
            with open(os.path.join(work, "train.log")) as f:
                m = re.search(r"dashboard on http://127\.0\.0\.1:(\d+)/", f.read())
            return int(m.group(1)) if m else None
        port = wait_for(port_in_log, "the dashboard's address in the train log")
        metrics = os.path.join(out, "metrics.jsonl")
        wait_for(lambda: os.path.exists(metrics) and '"kind":"eval"' in open(metrics).read() and
                 len(open(metrics).readlines()) >= 6, "an evaluation and five rows", 120)

        before = json.loads(get(port, "/api/status"))
        dom, console = chromium(f"http://127.0.0.1:{port}/", work, ["--dump-dom"])
        after = json.loads(get(port, "/api/status"))
        page = Page(dom)
        check(not page.errors.strip(), f"the page recorded errors: {page.errors.strip()}")
        check(not console, f"console messages: {console}")
        check(page.connection_class == "" and page.connection_text == "live",
              f"live run shows '{page.connection_text}' ({page.connection_class})")
        shown_rows = int(page.body.get("data-rows", -1))
        check(shown_rows >= 6, f"the page shows {shown_rows} rows")
        api = json.loads(get(port, "/api/metrics?after=0"))
        check(api["total"] >= shown_rows and api["stride"] == 1, f"API total {api['total']} stride {api['stride']}")
        check_curves(page, api["rows"][:shown_rows], "live run")
        # The status as shown: every field of the list; fixed ones as the API
        # says, counters between the API's answers before and after the page.
        check(list(page.cells)[:len(before["learner"])] == list(before["learner"]),
              "the status table's fields are not the API's, in its order")
        for name in ("algo", "total_updates", "replay_capacity", "actors_connected", "skipped_updates"):
            check(page.cells[name] == before["learner"][name], f"{name}: shown {page.cells[name]}, "
                                                                f"the API {before['learner'][name]}")
        check(list(page.tables.get("actors", {})) == ["actor 0"], f"the actors table shows {page.tables.get('actors')}")
        steps = int(re.search(r", (\d+) steps, ", page.tables["actors"]["actor 0"]).group(1))
        check(before["actors"][0]["env_steps"] <= steps <= after["actors"][0]["env_steps"],
              f"actor 0 shows {steps} steps, the API {before['actors'][0]['env_steps']}..{after['actors'][0]['env_steps']}")
        # The replay table: the API's fields in its order, fixed ones equal, counts between before and after.
        replay_shown = page.tables.get("replay", {})
        check(list(replay_shown) == list(before["replay"]), f"the replay table shows {list(replay_shown)}, the API "
                                                             f"{list(before['replay'])}")
        for name, value in before["replay"].items():
            if name in ("capacity", "min_size_to_sample", "samples_per_insert"):
                check(replay_shown[name] == value, f"replay {name}: shown {replay_shown[name]}, the API {value}")
        for name in ("size", "inserted"):
            check(before["replay"][name] <= replay_shown[name] <= after["replay"][name],
                  f"replay {name}: shown {replay_shown[name]}, the API {before['replay'][name]}..{after['replay'][name]}")
        for name in ("updates", "env_steps", "uptime_seconds"):
            check(before["learner"][name] <= page.cells[name] <= after["learner"][name],
                  f"{name}: shown {page.cells[name]}, the API {before['learner'][name]}..{after['learner'][name]}")
        # Figure 1's paths and Figure 2's maps of the newest checkpoint, as the API has them.
        paths = json.loads(get(port, "/api/figures/trajectories"))
        grid = json.loads(get(port, "/api/figures/uncertainty"))
        check(page.maps.get("paths") == len(paths["paths"]) == 12,
              f"the page draws {page.maps.get('paths')} flight paths, the API has {len(paths['paths'])}")
        for key in ("epistemic", "aleatoric"):
            check(page.maps.get(key) == len(grid[key]) == len(grid["xs"]) * len(grid["ys"]),
                  f"the {key} map has {page.maps.get(key)} cells, the API {len(grid[key])}")
        if args.screenshot:
            chromium(f"http://127.0.0.1:{port}/", work, [f"--screenshot={args.screenshot}"])
            with open(args.screenshot, "rb") as f:
                png = f.read()
            check(png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000, f"screenshot {args.screenshot}")
        saved_page = os.path.join(work, "page.html")
        with open(saved_page, "w") as f:
            f.write(get(port, "/"))
    finally:
        train.send_signal(signal.SIGTERM)
        code = train.wait(timeout=120)
    check(code == 0, f"desac train exited {code} on SIGTERM")

    # The finished run among others: the selector lists them, the curves are the whole file's.
    os.makedirs(os.path.join(runs, "empty-folder"))
    shutil.copytree(out, os.path.join(runs, "another-seed"))
    rows = rows_of(metrics, 10**9)
    shorter = rows[:len(rows) // 2]  # another run, with counts of its own
    with open(os.path.join(runs, "another-seed", "metrics.jsonl"), "w") as f:
        f.writelines(json.dumps(r) + "\n" for r in shorter)
    served = subprocess.Popen([args.desac, "dashboard", "--runs", runs, "--listen", "127.0.0.1:0"],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        line = wait_for(lambda: served.stdout.readline(), "desac dashboard's address")
        m = re.search(r"dashboard on http://127\.0\.0\.1:(\d+)/", line)
        check(m, f"desac dashboard printed '{line.strip()}'")
        port = int(m.group(1))
        for name, its_rows in (("live", rows), ("another-seed", shorter)):
            dom, console = chromium(f"http://127.0.0.1:{port}/?run={name}", work, ["--dump-dom"])
            page = Page(dom)
            check(not page.errors.strip() and not console, f"finished run {name}: errors {page.errors} {console}")
            check(page.options == ["another-seed", "live", "*"], f"run selector offers {page.options}")
            check(page.connection_text == "finished run", f"finished run shows '{page.connection_text}'")
            check(int(page.body.get("data-rows", -1)) == len(its_rows), f"finished run {name}: not every row shown")
            check_curves(page, its_rows, f"finished run {name}")
        # Both finished runs overlaid: a line a run in each curve, with its own
        # run's points (the selector's order), and no single newest value.
        dom, console = chromium(f"http://127.0.0.1:{port}/?run=*", work, ["--dump-dom"])
        page = Page(dom)
        check(not page.errors.strip() and not console, f"overlay: errors {page.errors} {console}")
        check(all(page.series.get(key) == 2 for key in CHARTS), f"overlay draws {page.series} series")
        counts = [len([r for r in rs if r.get("kind") != "eval"]) for rs in (shorter, rows)]
        for key in CHARTS:
            check(page.lines[key] == counts, f"overlay: {key} draws lines of {page.lines[key]} points, the runs "
                                             f"have {counts} rows")
            check(page.captions[key] == "", f"overlay: {key}'s caption says '{page.captions[key]}'")
    finally:
        served.send_signal(signal.SIGTERM)
        code = served.wait(timeout=30)
    check(code == 0, f"desac dashboard exited {code} on SIGTERM")

    # The saved page, its server gone: it says so instead of showing numbers.
    dom, _ = chromium(f"file://{saved_page}?server=http://127.0.0.1:{port}", work,
                      ["--dump-dom"])
    page = Page(dom)
    check(page.connection_class == "down" and "cannot reach the server" in page.connection_text,
          f"a page without its server shows '{page.connection_text}' ({page.connection_class})")
    learner_run(args.desac, work)
    shutil.rmtree(work)
    print("dashboard_browser_test: passed")


def address_in(log_path, pattern, what):
    def found():
        with open(log_path) as f:
            m = re.search(pattern, f.read())
        return m.group(1) if m else None
    return wait_for(found, what)


def learner_run(desac, work):
    """The distributed service: the page's status equals `desac status --json`'s."""
    config = os.path.join(work, "learner-config.json")
    with open(config, "w") as f:
        json.dump({"warmup_steps": 256, "log_every": 50, "push_every": 20, "eval_every": 0, "eval_episodes": 0,
                   "learner": {"batch_size": 32, "quantiles": 8, "target_quantiles": 8, "hidden": 16}}, f)
    processes = []

    def start(name, argv):
        log = open(os.path.join(work, f"{name}.log"), "w")
        processes.append(subprocess.Popen([desac, *argv], stdout=log, stderr=subprocess.STDOUT))
        return os.path.join(work, f"{name}.log")

    try:
        replay_log = start("replay", ["replay", "--listen", "127.0.0.1:0", "--min-size", "256",
                                      "--samples-per-insert", "32", "--error-buffer", "2048"])
        replay = address_in(replay_log, r"desac replay: listening on (127\.0\.0\.1:\d+)", "the replay's address")
        out = os.path.join(work, "learner-run")
        learner_log = start("learner", ["learner", "--listen", "127.0.0.1:0", "--replay", replay, "--config", config,
                                        "--updates", "1000000", "--out", out, "--dashboard-listen", "127.0.0.1:0"])
        learner = address_in(learner_log, r"desac learner: listening on (127\.0\.0\.1:\d+);", "the learner's address")
        port = int(address_in(learner_log, r"dashboard on http://127\.0\.0\.1:(\d+)/", "the learner's dashboard"))
        start("actor", ["actor", "--replay", replay, "--learner", learner, "--envs", "8"])
        metrics = os.path.join(out, "metrics.jsonl")
        wait_for(lambda: os.path.exists(metrics) and len(open(metrics).readlines()) >= 2, "two learner rows", 120)

        def status():
            answer = subprocess.run([desac, "status", "--learner", learner, "--json"], capture_output=True, text=True,
                                    timeout=30)
            check(answer.returncode == 0, f"desac status: {answer.stderr}")
            return json.loads(answer.stdout)
        before = status()
        dom, console = chromium(f"http://127.0.0.1:{port}/", work, ["--dump-dom"])
        after = status()
        page = Page(dom)
        check(not page.errors.strip() and not console, f"learner: errors {page.errors} {console}")
        check(set(before) <= set(page.cells), f"learner: fields missing from the page: {set(before) - set(page.cells)}")
        moving = {"updates", "env_steps", "policy_version", "episodes", "uptime_seconds"}
        for name, value in before.items():
            shown = page.cells[name]
            if name in moving:
                check(value <= shown <= after[name], f"learner: {name} shown {shown}, desac status {value}..{after[name]}")
            elif name in ("algo", "total_updates", "replay_capacity", "done", "skipped_updates"):
                check(shown == value, f"learner: {name} shown {shown}, desac status {value}")
        check(page.cells["actors_connected"] == 1, f"learner: {page.cells['actors_connected']} actors shown")
        shown = [c for c in page.cells if c.startswith("actor ")]
        check(len(shown) == 1, f"learner: the actors table has {shown}")
        print(f"learner: the page's {len(before)} status fields agree with desac status --json")
    finally:
        for p in reversed(processes):
            p.send_signal(signal.SIGTERM)
        codes = [p.wait(timeout=60) for p in processes]
    check(codes == [0, 0, 0], f"replay, learner and actor exited {codes} on SIGTERM")


if __name__ == "__main__":
    main()
