"""``tdacm up <compose-file> [--for SECONDS]``: run a stack, one OS process per service.

Logs are prefixed with the service name. Services start in ``depends_on`` order, each after its
dependencies' liveliness tokens appear (a service's token is its instance name, which is its
service name unless ``--set instance=...`` says otherwise: keep compose names equal to them).
Ctrl-C, SIGTERM or the end of ``--for`` stop everything (SIGTERM, then SIGKILL after a grace
period). Children get PR_SET_PDEATHSIG, so they die with the
launcher even when it is SIGKILLed. Restart policies follow docker-compose, with exponential
backoff; a service marked ``x-tdacm: {no_restart_in_contact: true}`` (the controller) is not
restarted if the last ``controller/status`` said the arm was in contact. Each child gets
``TDACM_RESTART_COUNT`` in its environment, how many times it was restarted (0 at the first
start; services/runtime/children.py): a restarted safety supervisor starts latched in HOLD
(``supervisor_restarted``) until the operator resets.

Exit status: 0 every service stopped cleanly; 1 a service failed (and was not restarted);
2 the compose file is invalid or a dependency never came up.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import logging
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from services.cli.compose import ServiceSpec, Stack, load_stack, substitution_env
from services.runtime.children import RESTART_ENV, die_with_parent
from services.runtime.signals import StopSignal
from tdacm.errors import ConfigError

log = logging.getLogger("tdacm.up")
GRACE_S = 8.0
READY_TIMEOUT_S = 20.0




def child_argv(spec: ServiceSpec) -> list[str]:
    """A leading ``tdacm`` (or ``python``) runs this interpreter, so a venv needs no PATH set-up."""
    if spec.argv[0] == "tdacm":
        return [sys.executable, "-m", "services.cli.main", *spec.argv[1:]]
    if spec.argv[0] in ("python", "python3"):
        return [sys.executable, *spec.argv[1:]]
    return spec.argv


@dataclass
class Child:
    spec: ServiceSpec
    proc: subprocess.Popen[bytes] | None = None
    restarts: int = 0
    started_mono: float = 0.0
    next_start_mono: float = 0.0
    final_rc: int | None = None


class Launcher:
    def __init__(self, stack: Stack, out: IO[str]) -> None:
        self.stack = stack
        self.out = out
        self.children = {n: Child(stack.services[n]) for n in stack.order}
        self.stopping = threading.Event()
        self.stop_signal: StopSignal | None = None
        self._print_lock = threading.Lock()
        self._session: Any = None
        self._alive: set[str] = set()
        self._in_contact = False
        self._bus_error = ""
        self.width = max(len(n) for n in self.children)

    def stop_requested(self) -> bool:
        """Whether to stop: ``stopping`` set, or a stop signal noted (said here, on the main
        thread, not in the handler: see services/runtime/signals.py)."""
        sig = self.stop_signal
        if sig is not None and sig.signum is not None and not self.stopping.is_set():
            self.say("up", f"signal {sig.signum}: stopping")
            self.stopping.set()
        return self.stopping.is_set()

    # -- output ---------------------------------------------------------------------------------
    def say(self, name: str, line: str) -> None:
        with self._print_lock:
            self.out.write(f"{name:<{self.width}} | {line}\n")
            self.out.flush()

    def _pump(self, name: str, stream: IO[bytes]) -> None:
        for raw in iter(stream.readline, b""):
            self.say(name, raw.decode(errors="replace").rstrip())
        stream.close()

    # -- bus watch (liveliness, contact) -----------------------------------------------------------
    def _watch_bus(self) -> None:
        if not self.stack.connect or self._session is not None:
            return
        from schemas import controller_pb2
        from services.runtime.bus import decode, open_session
        from services.runtime.settings import ZenohSettings

        try:
            self._session = open_session(ZenohSettings.model_validate(
                {**self.stack.bus, "mode": "client", "connect": [self.stack.connect]}))
        except Exception as exc:  # the router is not up yet, or this session is refused
            self._session = None
            if str(exc) != self._bus_error:
                self._bus_error = str(exc)
                self.say("up", f"cannot watch the bus at {self.stack.connect} yet: {exc}")
            return
        robot = os.environ.get("TDACM_ROBOT", "acm1")
        prefix = f"tdacm/{robot}/@live/"

        def on_live(sample: Any) -> None:
            name = str(sample.key_expr).removeprefix(prefix)
            if str(sample.kind).endswith("PUT"):
                self._alive.add(name)
            else:
                self._alive.discard(name)

        def on_status(sample: Any) -> None:
            try:
                msg = decode(controller_pb2.ControllerStatus, sample.payload.to_bytes(),
                             str(sample.encoding))
            except Exception:
                return
            self._in_contact = msg.mode == "contact"

        self._live_sub = self._session.liveliness().declare_subscriber(
            f"{prefix}**", on_live, history=True)
        self._status_sub = self._session.declare_subscriber(
            f"tdacm/{robot}/controller/status", on_status)

    def _wait_ready(self, name: str) -> bool:
        """Wait for a dependency's liveliness token (when the stack names a bus endpoint)."""
        if not self.stack.connect:
            time.sleep(0.3)
            return True
        deadline = time.monotonic() + READY_TIMEOUT_S
        while time.monotonic() < deadline and not self.stop_requested():
            self._watch_bus()
            if name in self._alive:
                return True
            child = self.children[name]
            if child.proc is not None and child.proc.poll() is not None:
                return False
            time.sleep(0.05)
        return False

    # -- processes ------------------------------------------------------------------------------
    def start(self, child: Child) -> None:
        env = dict(os.environ)
        env.update(child.spec.environment)
        env.setdefault("PYTHONUNBUFFERED", "1")
        env[RESTART_ENV] = str(child.restarts)
        child.proc = subprocess.Popen(child_argv(child.spec), stdout=subprocess.PIPE,
                                      stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env,
                                      preexec_fn=functools.partial(die_with_parent,
                                                                   child.spec.nice),
                                      start_new_session=True)
        child.started_mono = time.monotonic()
        assert child.proc.stdout is not None
        threading.Thread(target=self._pump, args=(child.spec.name, child.proc.stdout),
                         daemon=True).start()
        self.say("up", f"started {child.spec.name} (pid {child.proc.pid})")

    def _should_restart(self, child: Child, rc: int) -> bool:
        policy = child.spec.restart
        if policy == "no" or (policy == "on-failure" and rc == 0):
            return False
        if child.spec.no_restart_in_contact and self._in_contact:
            self.say("up", f"not restarting {child.spec.name}: the arm was in contact when it "
                           "died; restart it by hand once the arm is safe")
            return False
        if child.restarts >= child.spec.max_restarts:
            self.say("up", f"not restarting {child.spec.name}: {child.restarts} restarts")
            return False
        return True

    def supervise_once(self) -> None:
        now = time.monotonic()
        for child in self.children.values():
            if child.proc is None:
                if child.final_rc is None and child.next_start_mono and now >= child.next_start_mono:
                    child.restarts += 1
                    self.say("up", f"restarting {child.spec.name} (#{child.restarts})")
                    self.start(child)
                continue
            rc = child.proc.poll()
            if rc is None:
                continue
            child.proc = None
            self.say("up", f"{child.spec.name} exited with status {rc}")
            if self._should_restart(child, rc):
                ran = now - child.started_mono
                backoff = child.spec.backoff_s * (2 ** min(child.restarts, 5)) if ran < 30 else 0.0
                child.next_start_mono = now + min(backoff, 10.0) + 1e-6
            else:
                child.final_rc = rc

    def _stop_wave(self, wave: list[Child]) -> None:
        for c in wave:
            assert c.proc is not None
            with contextlib.suppress(ProcessLookupError):
                os.killpg(c.proc.pid, signal.SIGTERM)
        deadline = time.monotonic() + GRACE_S
        for c in wave:
            assert c.proc is not None
            try:
                rc = c.proc.wait(max(0.05, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                self.say("up", f"{c.spec.name} ignored SIGTERM for {GRACE_S:.0f} s: killing it")
                os.killpg(c.proc.pid, signal.SIGKILL)
                rc = c.proc.wait()
            c.final_rc = rc if rc >= 0 else (0 if rc == -signal.SIGTERM else 128 - rc)
            c.proc = None

    def stop_all(self) -> None:
        """Stop in waves, dependents first: a service's dependencies (the router above all) stay
        up until it has stopped, so nothing blocks publishing into a router that is gone."""
        self.stopping.set()
        while True:
            running = [c for c in self.children.values() if c.proc is not None]
            if not running:
                break
            needed = {d for c in running for d in c.spec.depends_on}
            wave = [c for c in running if c.spec.name not in needed] or running
            self._stop_wave(wave)
        if self._session is not None:
            self._session.close()
            self._session = None

    def run(self, duration_s: float | None) -> int:
        t0 = time.monotonic()
        for name in self.stack.order:
            if self.stop_requested():
                break
            for dep in self.stack.services[name].depends_on:
                if not self._wait_ready(dep):
                    self.say("up", f"{dep} did not come up within {READY_TIMEOUT_S:.0f} s; stopping")
                    self.stop_all()
                    return 2
            self.start(self.children[name])
        self._watch_bus()
        last_progress = time.monotonic()
        while not self.stop_requested():
            self.supervise_once()
            now = time.monotonic()
            if duration_s is not None and now - t0 >= duration_s:
                self.say("up", f"--for {duration_s:g} s elapsed: stopping")
                break
            if all(c.proc is None and c.final_rc is not None for c in self.children.values()):
                self.say("up", "every service has exited")
                break
            if now - last_progress >= 5.0:
                running = sum(c.proc is not None for c in self.children.values())
                total = f" / {duration_s:g} s" if duration_s else ""
                self.say("up", f"{now - t0:.0f} s{total}: {running}/{len(self.children)} running")
                last_progress = now
            time.sleep(0.05)
        self.stop_all()
        failed = {n: c.final_rc for n, c in self.children.items() if c.final_rc not in (0, None)}
        if failed:
            self.say("up", f"failed: {failed}")
            return 1
        self.say("up", "all services stopped cleanly")
        return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="tdacm up", description=__doc__.split("\n\n")[0])
    parser.add_argument("compose_file", type=Path)
    parser.add_argument("--for", dest="duration", type=float, default=None, metavar="SECONDS",
                        help="stop everything after this many seconds")
    parser.add_argument("--profile", action="append", default=[], metavar="NAME",
                        help="also start the services of this compose profile (repeatable)")
    parser.add_argument("--check", action="store_true",
                        help="validate the stack (compose keys, every service's settings under "
                        "its environment) without starting it; exit 2 on a problem")
    parser.add_argument("--env-file", action="append", default=[], type=Path, metavar="FILE",
                        help="KEY=VALUE lines for the ${VAR} expansion of the compose file, "
                        "under the environment (repeatable; e.g. deploy/hil-2core.env)")
    args = parser.parse_args(argv)
    try:
        env = substitution_env(args.env_file)
    except ConfigError as exc:
        print(f"tdacm up: {exc}", file=sys.stderr)
        return 2
    if args.check:
        from services.cli.stackcheck import main as check

        return check(args.compose_file, env)
    logging.basicConfig(level=logging.INFO)
    try:
        stack = load_stack(args.compose_file, env=env, profiles=args.profile)
    except ConfigError as exc:
        print(f"tdacm up: {exc}", file=sys.stderr)
        return 2
    launcher = Launcher(stack, sys.stdout)

    launcher.stop_signal = StopSignal()  # noted by the handler, acted on by the loops
    return launcher.run(args.duration)
