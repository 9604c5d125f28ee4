"""``kinlab station PROTOCOL.yaml``: the guided protocol run in an ordinary terminal (works over SSH).

The station walks through the protocol's trials in order and shows, for each, the motion
and its instruction. Keys (single key presses, no Enter needed):

=========  ==========================================================================
space      start the trial; while recording: stop it (when the protocol has no fixed length)
enter      after a trial: accept it and go on (space does the same)
r          after a trial: redo it — the take is kept, marked ``redo``, and recorded again
n          add a note (to the take just recorded, else to the run); Enter ends the note
s          skip this trial
c          run the pre-trial checks again
q          quit (the state is kept in the output folder; start the station again to resume)
=========  ==========================================================================

Each take is recorded by a child ``kinlab record`` process with the protocol's device,
MOCAP link and background clip — the same recorder and the same files as the command —
into ``ROOT/S1_M02_T1`` (a redo into ``S1_M02_T1_take2``, ...; nothing is overwritten).
The child dies with the station (Linux parent-death signal SIGTERM: the recorder closes
its file cleanly), so after a SIGKILL or a closed terminal the take is found on resume,
marked ``interrupted`` and recorded again. State: :mod:`station.journal`.
"""

from __future__ import annotations

import os
import re
import select
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from capture import sessionfiles
from station.journal import Journal, State, Take, write_take_file
from station.protocol import Protocol, TrialPlan

_ANSI = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]")


def _pdeathsig() -> None:  # runs in the child between fork and exec
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:
        pass


class Keys:
    """Single key presses from stdin (cbreak mode when stdin is a terminal)."""

    def __init__(self, stream=None) -> None:
        self.stream = stream or sys.stdin
        self.fd = self.stream.fileno()
        self._old: list | None = None  # termios attributes while in cbreak mode

    def __enter__(self) -> Keys:
        if os.isatty(self.fd):
            import termios
            import tty

            self._old = termios.tcgetattr(self.fd)
            tty.setcbreak(self.fd)
        return self

    def __exit__(self, *exc) -> None:
        if self._old is not None:
            import termios

            termios.tcsetattr(self.fd, termios.TCSADRAIN, self._old)

    def get(self, timeout: float | None) -> str | None:
        r, _, _ = select.select([self.fd], [], [], timeout)
        if not r:
            return None
        b = os.read(self.fd, 1)
        if not b:
            raise EOFError("the terminal closed")
        return b.decode(errors="replace")

    def line(self, echo) -> str:
        buf = ""
        while True:
            k = self.get(None)
            if k in ("\r", "\n"):
                return buf
            if k in ("\x7f", "\b"):
                buf = buf[:-1]
            elif k == "\x1b":
                return ""
            elif k and k.isprintable():
                buf += k
            echo(buf)


class Recording:
    """A child ``kinlab record`` with its stderr on a pseudo-terminal (live status line)."""

    def __init__(self, argv: list[str]) -> None:
        master, slave = os.openpty()
        env = dict(os.environ)
        root = str(Path(__file__).resolve().parents[1])
        env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "kinlab", "record", *argv],
            stdin=subprocess.DEVNULL,
            stdout=slave,
            stderr=slave,
            env=env,
            preexec_fn=_pdeathsig,
            start_new_session=True,
            close_fds=True,
        )
        os.close(slave)
        self._master = master
        self.status = ""
        self.lines: list[str] = []
        self.started = False
        self._t = threading.Thread(target=self._read, daemon=True)
        self._t.start()

    def _read(self) -> None:
        buf = ""
        while True:
            try:
                data = os.read(self._master, 4096)
            except OSError:
                break
            if not data:
                break
            buf += data.decode(errors="replace")
            parts = re.split(r"[\r\n]", buf)
            buf = parts.pop()
            for p in parts:
                p = _ANSI.sub("", p).strip()
                if not p:
                    continue
                if p.startswith(("background", "trial", "starting")) and "|" in p:
                    self.status, self.started = p, True
                else:
                    self.lines.append(p)
        try:
            os.close(self._master)
        except OSError:
            pass

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)

    def wait(self) -> int:
        rc = self.proc.wait()
        self._t.join(2)
        return rc

    @property
    def error(self) -> str:
        errs = [ln for ln in self.lines if ln.startswith("kinlab: error:") or "warning" in ln]
        return " ".join(errs)


class Station:
    def __init__(
        self,
        proto: Protocol,
        *,
        run_checks: bool = True,
        out=None,
        keys: Keys | None = None,
        check_window_s: float = 1.0,
    ) -> None:
        from rich.console import Console

        self.p = proto
        self.root = Path(proto.output)
        self.journal = Journal(self.root)
        self.run_checks = run_checks
        self.check_window_s = check_window_s
        self.console = Console(file=out or sys.stdout, highlight=False, soft_wrap=False)
        self.keys = keys or Keys()
        self.plan = proto.plan()
        self.message = ""
        self.check_lines: list[str] = []
        self.quit = False
        self.show_all_checks = False

    # ------------------------------------------------------------------ state
    @property
    def state(self) -> State:
        return self.journal.state()

    def next_trial(self, st: State) -> TrialPlan | None:
        for t in self.plan:
            if st.accepted(t.motion, t.trial) is None and (t.motion, t.trial) not in st.skipped:
                return t
        return None

    def session_name(self, t: TrialPlan, st: State) -> tuple[str, int]:
        base = t.session_name(self.p.subject)
        k = len([x for x in st.takes_of(t.motion, t.trial) if x.status != "failed"]) + 1
        while True:
            name = base if k == 1 else f"{base}_take{k}"
            if not (self.root / name).exists():
                return name, k
            k += 1

    def resume(self) -> None:
        """Takes whose recording the station did not see end were interrupted (station killed)."""
        st = self.state
        for t in st.takes:
            if t.status == "recording":
                t.status = "interrupted"
                t.qc = "interrupted: the station stopped while recording"
                self.journal.append("interrupted", session=t.session, qc=t.qc)
                write_take_file(self.root, t)
                self.message = (
                    f"resumed: take {t.session} was interrupted (kept, marked interrupted);"
                    " that trial is recorded again"
                )
        if st.takes and not self.message:
            self.message = f"resumed: {sum(x.status == 'accepted' for x in st.takes)} trials done before"

    # ------------------------------------------------------------------ screen
    def header(self, st: State) -> None:
        c = self.console
        c.clear()
        done = sum(1 for t in self.plan if st.accepted(t.motion, t.trial))
        skipped = sum(1 for t in self.plan if (t.motion, t.trial) in st.skipped)
        n = len(self.plan)
        bar_w = 30
        fill = int(bar_w * (done + skipped) / n) if n else bar_w
        c.print(f"[bold]kinlab station[/]  subject [bold]{self.p.subject}[/]  protocol {Path(self.p.source).name}")
        c.print(
            f"output {self.root}"
            + (f"   live preview ws://{self.p.preview} (while recording)" if self.p.preview else "")
            + (" with the live skeleton" if self.p.preview and self.p.track else "")
        )
        c.print(
            f"[{'#' * fill}{'.' * (bar_w - fill)}] {done}/{n} done, {skipped} skipped,"
            f" {sum(t.status in ('redo', 'interrupted') for t in st.takes)} takes redone",
            markup=False,
        )
        c.print("-" * 78)

    def show_trial(self, t: TrialPlan, name: str, take: int) -> None:
        c = self.console
        length = f"{t.duration_s:g} s (stops by itself)" if t.duration_s else "until you press space"
        c.print(
            f"NEXT  [bold]{t.motion}[/] trial {t.trial}" + (f" (take {take})" if take > 1 else "") + f"   -> {name}"
        )
        import textwrap

        c.print(textwrap.fill(t.instruction, 78, initial_indent="      ", subsequent_indent="      "), markup=False)
        c.print(f"      length: {length}; background clip {self.p.background_s:g} s first (room empty)")

    def footer(self, keys: str) -> None:
        c = self.console
        c.print("-" * 78)
        if self.check_lines:
            tags = [ln.split()[0] for ln in self.check_lines]
            c.print(
                f"checks: {tags.count('PASS')} pass, {tags.count('WARN')} warn, {tags.count('FAIL')} fail"
                + ("" if "FAIL" in tags else " (c: details)"),
                markup=False,
            )
            for ln in self.check_lines:
                if not ln.startswith("PASS") and (self.show_all_checks or ln.startswith("FAIL")):
                    c.print(ln, markup=False)
            if self.show_all_checks:
                for ln in self.check_lines:
                    if ln.startswith("PASS"):
                        c.print(ln, markup=False)
        if self.message:
            c.print(self.message, markup=False)
        c.print(keys, markup=False)

    # ------------------------------------------------------------------ checks
    def full_checks(self) -> bool:
        """`kinlab check` in a child process (the device and the MOCAP link); True when nothing failed."""
        import json

        self.header(self.state)
        self.console.print("running pre-trial checks (sensor, MOCAP link, disk, calibration, subject) ...")
        env = dict(os.environ)
        env["PYTHONPATH"] = str(Path(__file__).resolve().parents[1]) + (
            os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else ""
        )
        r = subprocess.run(
            [sys.executable, "-m", "kinlab", "check", self.p.source, "--json", "--window", str(self.check_window_s)],
            capture_output=True,
            text=True,
            env=env,
            preexec_fn=_pdeathsig,
        )
        try:
            rows = json.loads(r.stdout)["checks"]
        except (ValueError, KeyError):
            self.check_lines = [f"checks: could not run ({r.stderr.strip()[-300:]})"]
            return False
        return self._show_checks(rows)

    def fast_checks(self) -> bool:
        from station.checks import fast_checks

        return self._show_checks([r.to_dict() for r in fast_checks(self.p)], keep_device=True)

    def _show_checks(self, rows: list[dict], keep_device: bool = False) -> bool:
        old = {ln.split()[1].rstrip(":"): ln for ln in self.check_lines if len(ln.split()) > 1} if keep_device else {}
        lines = []
        names = {r["name"] for r in rows}
        for name in ("sensor", "registration", "mocap"):
            if name in old and name not in names:
                lines.append(old[name])
        for r in rows:
            tag = {"pass": "PASS", "warn": "WARN", "fail": "FAIL"}[r["status"]]
            lines.append(f"{tag} {r['name']}: {r['detail']}" + (f" -> {r['fix']}" if r["status"] != "pass" else ""))
        self.check_lines = lines
        return not any(r["status"] == "fail" for r in rows)

    # ------------------------------------------------------------------ one take
    def record_argv(self, t: TrialPlan, name: str) -> list[str]:
        p = self.p
        argv = [
            str(self.root / name),
            "--device",
            p.device_for(t),
            "--subject",
            p.subject,
            "--motion",
            t.motion,
            "--trial",
            str(t.trial),
            "--mocap",
            p.mocap or "none",
            "--background",
            f"{p.background_s:g}",
        ]
        if p.operator:
            argv += ["--operator", p.operator]
        if t.duration_s:
            argv += ["--seconds", f"{t.duration_s:g}"]
        if p.preview:
            argv += ["--preview", p.preview]
            if p.track:
                argv += ["--track"]
        return argv

    def record(self, t: TrialPlan) -> Take | None:
        st = self.state
        name, k = self.session_name(t, st)
        self.journal.append("take", session=name, motion=t.motion, trial=t.trial, take=k)
        rec = Recording(self.record_argv(t, name))
        stop_sent = False
        t0 = time.monotonic()
        while rec.proc.poll() is None:
            self.header(st)
            self.show_trial(t, name, k)
            from rich.markup import escape

            # the child's text is not markup (fakenect writes "Warning: No more lines in [PATH]" into it)
            status = escape(rec.status) if rec.status else "starting the recorder ..."
            self.console.print(f"[bold red]RECORDING[/] {time.monotonic() - t0:5.1f} s  {status}")
            self.footer("[space] stop the trial" if not t.duration_s else "(fixed length; [space] stops early)")
            key = self.keys.get(0.5)
            if key == " " and rec.started and not stop_sent:
                rec.stop()
                stop_sent = True
        rc = rec.wait()
        created = (self.root / name / sessionfiles.CAPTURE).is_file()
        take = Take(name, t.motion, t.trial, k, rc=rc)
        if not created:
            take.status = "failed"
            take.error = rec.error or f"kinlab record exited with status {rc}"
            self.journal.append("recorded", session=name, rc=rc, created=False, error=take.error)
            self.message = (
                f"NOT RECORDED: {take.error}\n  Check the sensor and the sync box"
                " (nothing was lost); press [space] to try again."
            )
            return None
        from station.qc import quick_qc, write_report

        self.header(st)
        self.console.print(f"quick QC of {name} ...")
        try:
            rep = quick_qc(self.root / name, mocap_rate_hz=self.p.mocap_rate_hz)
            write_report(rep, self.root / name)
            take.qc, take.verdict = rep.line, rep.verdict
        except Exception as exc:  # QC must never lose a take
            take.qc, take.verdict = f"QC failed: {exc}", "redo"
        if rc != 0 and rec.error:
            take.qc = f"{take.qc} | recorder: {rec.error}"
        take.status = "pending"
        self.journal.append("recorded", session=name, rc=rc, created=True, qc=take.qc, verdict=take.verdict)
        write_take_file(self.root, take)
        return take

    def decide(self, take: Take) -> None:
        """Show the QC verdict; accept, redo, note or quit."""
        while True:
            st = self.state
            self.header(st)
            self.console.print(f"DONE  [bold]{take.session}[/]  ({take.motion} trial {take.trial}, take {take.take})")
            style = "green" if take.verdict == "ok" else "bold red"
            from rich.markup import escape

            self.console.print(f"QC    [{style}]{escape(take.qc)}[/]", soft_wrap=True)
            for n in (st.by_session(take.session) or take).notes:
                self.console.print(f"note  {n}", markup=False)
            self.footer("[enter] accept and go on   [r] redo (this take is kept, marked)   [n] note   [q] quit")
            key = self.keys.get(None)
            if key in ("\r", "\n", " "):
                self.journal.append("accept", session=take.session)
                self._mark(take.session, "accepted")
                self.message = f"accepted {take.session}"
                return
            if key == "r":
                self.journal.append("redo", session=take.session)
                self._mark(take.session, "redo")
                self.message = (
                    f"{take.session} kept and marked 'redo'; recording {take.motion} trial {take.trial} again"
                )
                return
            if key == "n":
                self.note(take.session)
            if key == "q":
                self.quit = True
                return

    def _mark(self, session: str, status: str) -> None:
        t = self.state.by_session(session)
        if t is not None:
            t.status = status
            write_take_file(self.root, t)

    def note(self, session: str | None) -> None:
        prompt = "note (Enter ends, Esc cancels): "
        self.console.print(prompt, end="", markup=False)

        def echo(buf: str) -> None:  # cbreak mode does not echo: show the line as it is typed
            f = self.console.file
            f.write("\r\x1b[2K" + prompt + buf)
            f.flush()

        text = self.keys.line(echo)
        if text.strip():
            self.journal.append("note", text=text.strip(), **({"session": session} if session else {}))
            if session:
                t = self.state.by_session(session)
                if t is not None:
                    write_take_file(self.root, t)
            self.message = f"note saved{' to ' + session if session else ''}"

    # ------------------------------------------------------------------ main loop
    def run(self) -> int:
        with self.keys:
            self.resume()
            pend = self.state.pending()
            if pend is not None:
                self.decide(pend)
            if self.run_checks and not self.quit:
                if not self.full_checks():
                    if not self.blocked_by_checks():
                        return 1
            while not self.quit:
                st = self.state
                t = self.next_trial(st)
                if t is None:
                    return self.finish(st)
                ok = self.fast_checks() if self.run_checks else True
                if not ok and not self.blocked_by_checks(fast=True):
                    return 1
                name, k = self.session_name(t, st)
                self.header(st)
                self.show_trial(t, name, k)
                last = [x for x in st.takes if x.status != "recording"]
                if last:
                    lt = last[-1]
                    self.console.print(f"last  {lt.session} ({lt.status}): {lt.qc or lt.error}", markup=False)
                self.footer("[space] start   [s] skip   [n] note   [c] checks   [q] quit")
                key = self.keys.get(None)
                self.show_all_checks = False
                if key == " ":
                    self.message = ""
                    take = self.record(t)
                    if take is not None:
                        self.decide(take)
                elif key == "s":
                    self.journal.append("skip", motion=t.motion, trial=t.trial)
                    self.message = f"skipped {t.motion} trial {t.trial}"
                elif key == "n":
                    self.note(last[-1].session if last else None)
                elif key == "c":
                    self.full_checks()
                    self.show_all_checks = True
                    continue
                elif key == "q":
                    self.quit = True
            self.header(self.state)
            self.console.print("station stopped; the state is in the output folder: run the same command to resume")
            return 0

    def blocked_by_checks(self, fast: bool = False) -> bool:
        """A check failed: wait for the operator (check again / ignore / quit). True = go on."""
        while True:
            self.header(self.state)
            self.console.print("[bold red]a pre-trial check failed[/]: fix it, then press [c] to check again")
            self.footer("[c] check again   [i] ignore and go on   [q] quit")
            key = self.keys.get(None)
            if key == "c":
                if self.fast_checks() if fast else self.full_checks():
                    return True
            elif key == "i":
                self.message = "check failure ignored by the operator"
                self.journal.append(
                    "note",
                    text="pre-trial check failure ignored: "
                    + " | ".join(ln for ln in self.check_lines if ln.startswith("FAIL")),
                )
                return True
            elif key == "q":
                self.quit = True
                return False

    def finish(self, st: State) -> int:
        self.header(st)
        acc = [t for t in st.takes if t.status == "accepted"]
        self.console.print(
            f"PROTOCOL COMPLETE: {len(acc)} trials accepted, {len(st.skipped)} skipped,"
            f" {sum(t.status == 'redo' for t in st.takes)} redo takes,"
            f" {sum(t.status == 'interrupted' for t in st.takes)} interrupted takes kept"
        )
        self.console.print(f"sessions in {self.root}; list them with: kinlab ls {self.root}")
        return 0
