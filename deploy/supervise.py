"""``reactive-nav up | down | status``: the router and the services as long-lived processes under
supervisord, restarted when they die, for a deployed robot (``reactive-nav run`` is the one-shot,
scored run).

``up`` writes ``supervisord.conf`` into a run directory (default ``out/supervise/``: the config,
supervisord's unix socket, pidfile and log, and ``logs/NAME.log`` per program; no inet port),
starts supervisord on it and returns once every program is RUNNING and every service holds its
liveliness token. ``status`` shows each program's state; ``down`` stops them all and supervisord.

With ``--connect ENDPOINT`` no router runs here and the services join that router as clients:
the sim on one host and the controllers on another (see deploy/README.md).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import re
import shlex
import subprocess
import sys
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from common.liveliness import Liveliness
from common.node import CLOCK_MODES, configure_logging
from common.params import PROFILES
from common.robot import load_robot
from common.topics import DEFAULT_NAMESPACE, check_namespace
from deploy import secure
from deploy.launch import (
    LOOPBACK,
    STOP_GRACE_S,
    STOP_SIGNAL,
    check_parameters,
    client_config,
    endpoint,
    pipeline_flags,
    service_command,
    split_overrides,
)
from deploy.router import CONFIG_DIR, ROUTER_CONFIG
from deploy.services import CONTROLLERS, OPTIONAL_MODULES, SERVICE_MODULES
from sim_bridge.rooms import check_placement
from sim_bridge.scenario import ScenarioError, load_scenario, resolve

log = logging.getLogger(__name__)

ROUTER = "router"
DEFAULT_RUN_DIR = Path("out") / "supervise"
DEFAULT_PORT = 7447
WILDCARD_HOST = "0.0.0.0"  # the router listens on every interface: other hosts, a laptop
ONE_HOST_CONFIG = CONFIG_DIR / "one-host.json5"
MULTI_HOST_CONFIG = CONFIG_DIR / "multi-host-client.json5"
PROJECT_ROOT = Path(__file__).resolve().parents[1]

START_SECS = 3  # up this long after a start: RUNNING (a quicker exit is a failed start)
START_RETRIES = 5  # failed starts in a row before a program is FATAL
STOP_WAIT_S = int(STOP_GRACE_S)  # after the stop signal, SIGKILL once this has passed
PRIORITY = {ROUTER: 100, **dict.fromkeys(CONTROLLERS, 200), "sim": 300}  # lower starts first
UP_TIMEOUT_S = 90.0  # every program RUNNING and every service alive (loaded 2-core machine)
DOWN_MARGIN_S = 10.0  # beyond each program's stop wait, for supervisord to exit
CTL_TIMEOUT_S = 30.0  # one supervisorctl call
POLL_S = 0.25  # between two looks at supervisorctl status while waiting for a state
SOCKET_MODE = "0700"  # supervisorctl for this user only: the socket is the only control channel
SOCKET_PATH_MAX = 107  # bytes of a unix socket path (Linux sun_path, less its NUL)
LOG_TAIL_LINES = 15
EXIT_NOT_RUNNING = 3  # `status` when some program is not RUNNING (LSB status convention)

STATUS_LINE = re.compile(
    r"^(?P<name>\S+)\s+(?P<state>STOPPED|STARTING|RUNNING|BACKOFF|STOPPING|EXITED|FATAL|UNKNOWN)"
    r"\b(?:.*\bpid (?P<pid>\d+))?"
)


class DeployError(RuntimeError):
    """Something `up` or `down` could not do, said for a person to act on."""


@dataclass(frozen=True)
class RunDir:
    """Where one supervisord keeps its config, socket, pidfile and logs."""

    root: Path

    @property
    def conf(self) -> Path:
        return self.root / "supervisord.conf"

    @property
    def socket(self) -> Path:
        return self.root / "supervisor.sock"

    @property
    def pidfile(self) -> Path:
        return self.root / "supervisord.pid"

    @property
    def log(self) -> Path:
        return self.root / "supervisord.log"

    @property
    def logs(self) -> Path:
        return self.root / "logs"

    def program_log(self, name: str) -> Path:
        return self.logs / f"{name}.log"

    def log_tail(self, name: str, lines: int = LOG_TAIL_LINES) -> str:
        path = self.program_log(name)
        if not path.exists():
            return ""
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])

    def supervisord_pid(self) -> int | None:
        """supervisord's pid while it runs, else None."""
        try:
            pid = int(self.pidfile.read_text().strip())
        except (OSError, ValueError):
            return None
        return pid if pid_alive(pid) and _is_supervisord(pid) else None


@dataclass(frozen=True)
class Deployment:
    """What `up` runs: which programs, joined how, on which scenario."""

    scenario_file: Path
    namespace: str = DEFAULT_NAMESPACE
    clock: str = "realtime"
    profile: str = "default"
    port: int = DEFAULT_PORT
    host: str = WILDCARD_HOST
    connect: str | None = None  # another host's router: no router here, services as clients
    services: tuple[str, ...] = tuple(SERVICE_MODULES)
    overrides: tuple[str, ...] = ()  # SERVICE.NAME=VALUE
    certs: Path | None = None  # --secure: TLS, mTLS and the ACL with these (deploy/certs.py)
    clients: bool = False  # --clients: every service a client, every message through the router
    awaits: tuple[str, ...] = ()  # --await: more tokens the sim's clock waits for (a watcher)

    @property
    def hosts_router(self) -> bool:
        return self.connect is None

    @property
    def link(self) -> str:
        """How the services join: peers of each other on the router's host, clients of the
        router otherwise (another host, the secure deployment, or asked for)."""
        one_host_peers = self.hosts_router and self.certs is None and not self.clients
        return "peer" if one_host_peers else "client"

    @property
    def router_listen(self) -> str:
        if self.certs is not None:
            return secure.endpoint(self.host, self.port)
        return endpoint(self.port, self.host)

    @property
    def join(self) -> str:
        """The router endpoint the services (and `up`'s own check) connect to."""
        if self.connect is not None:
            return self.connect
        if self.certs is not None:  # the name the router's certificate holds for this host
            return secure.endpoint(
                "localhost" if self.host == WILDCARD_HOST else self.host, self.port
            )
        return endpoint(self.port, LOOPBACK if self.host == WILDCARD_HOST else self.host)

    def check_secure(self) -> None:
        """ValueError for a secure deployment that cannot be one."""
        if self.certs is None:
            return
        if "ros2_gateway" in self.services:
            raise ValueError(
                "--secure: the access control covers this namespace's keys only, not a ROS 2 "
                "robot's; run ros2_gateway without --secure"
            )
        missing = [f"{n}.json5" for n in (*self.services, secure.LAUNCHER)]
        missing = [f for f in missing if not (self.certs / f).exists()]
        if self.hosts_router and not (self.certs / f"{secure.ROUTER}.pem").exists():
            missing.append(f"{secure.ROUTER}.pem")
        if missing:
            raise ValueError(
                f"--secure {self.certs}: no {', '.join(missing)} (make them with "
                f"`reactive-nav certs {self.certs}`)"
            )

    def router_file(self, run_dir: RunDir) -> Path:
        """Where the secure router's configuration (its ACL) is written."""
        return run_dir.root / "router.json5"

    def session_config(self) -> zenoh.Config:
        """`up`'s own session: a client of the router, as the launcher identity if secure."""
        if self.certs is None:
            return client_config(self.join)
        conf = zenoh.Config.from_file(str(self.certs / f"{secure.LAUNCHER}.json5"))
        conf.insert_json5("connect/endpoints", json.dumps([self.join]))
        return conf

    @property
    def programs(self) -> list[str]:
        return ([ROUTER] if self.hosts_router else []) + list(self.services)


@dataclass(frozen=True)
class ProgramState:
    state: str
    pid: int | None = None


@dataclass
class Status:
    """``supervisorctl status``, parsed; ``text`` as it printed it."""

    text: str
    programs: dict[str, ProgramState] = field(default_factory=dict)

    def all_running(self, names: Iterable[str]) -> bool:
        return all(self.state(n) == "RUNNING" for n in names)

    def state(self, name: str) -> str | None:
        program = self.programs.get(name)
        return program.state if program else None


# --- processes --------------------------------------------------------------------------------


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie (an exited daemon that nobody reaped
    yet still answers signal 0)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return False  # exited since the signal
    except OSError:
        return True  # no /proc here: signal 0 said it exists
    return stat.rpartition(")")[2].split()[0] != "Z"


def _is_supervisord(pid: int) -> bool:
    """Whether ``pid`` is a supervisord (not another process that got a stale pidfile's pid)."""
    try:
        return b"supervisord" in Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return True  # no /proc: trust the pidfile


def wait_gone(pids: Iterable[int], timeout_s: float) -> set[int]:
    """Wait until none of ``pids`` is alive; the ones still alive at the deadline."""
    alive = set(pids)
    deadline = time.monotonic() + timeout_s
    while True:
        alive = {pid for pid in alive if pid_alive(pid)}
        if not alive or time.monotonic() >= deadline:
            return alive
        time.sleep(POLL_S)


# --- the supervisord configuration ------------------------------------------------------------


def program_commands(
    deployment: Deployment, run_dir: RunDir = RunDir(DEFAULT_RUN_DIR)
) -> dict[str, list[str]]:
    """Each program's command line, the router first and the sim last (start order). Secure,
    every service is a client of the router with its own identity's configuration."""
    by_service = split_overrides(deployment.overrides)

    def zenoh_file(name: str) -> Path:
        if deployment.certs is not None:
            return deployment.certs / f"{name}.json5"
        return ONE_HOST_CONFIG if deployment.link == "peer" else MULTI_HOST_CONFIG

    extra = {
        name: ["--config", str(zenoh_file(name)), *flags]
        for name, flags in pipeline_flags(
            str(deployment.scenario_file), by_service, deployment.awaits
        ).items()
    }
    commands = {}
    if deployment.hosts_router:
        router_file = ROUTER_CONFIG if deployment.certs is None else deployment.router_file(run_dir)
        commands[ROUTER] = [
            sys.executable,
            "-m",
            "deploy.router",
            "--config",
            str(router_file),
            "--listen",
            deployment.router_listen,
        ]
    for name in (*SERVICE_MODULES, *OPTIONAL_MODULES):
        if name in deployment.services:
            commands[name] = service_command(
                name,
                deployment.join,
                deployment.namespace,
                deployment.clock,
                deployment.profile,
                by_service[name],
                extra[name],
                link=deployment.link,
            )
    return commands


def _value(text: str) -> str:
    """``text`` as a supervisord value (it expands ``%(name)s``, so a literal % is doubled)."""
    return text.replace("%", "%%")


def _environment(env: Mapping[str, str]) -> str:
    return ",".join(f'{key}="{value}"' for key, value in env.items())


def supervisord_conf(run_dir: RunDir, commands: Mapping[str, Sequence[str]]) -> str:
    """The supervisord configuration running ``commands``, everything under ``run_dir``."""
    env = {"MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "PYTHONUNBUFFERED": "1"}
    sections: dict[str, dict[str, object]] = {
        "unix_http_server": {"file": run_dir.socket, "chmod": SOCKET_MODE},
        "supervisord": {
            "logfile": run_dir.log,
            "pidfile": run_dir.pidfile,
            "childlogdir": run_dir.logs,
            "directory": PROJECT_ROOT,
            "identifier": "reactive-nav",
        },
        "rpcinterface:supervisor": {
            "supervisor.rpcinterface_factory": "supervisor.rpcinterface:make_main_rpcinterface"
        },
        "supervisorctl": {"serverurl": f"unix://{run_dir.socket}"},
    }
    for name, command in commands.items():
        sections[f"program:{name}"] = {
            "command": shlex.join(command),
            "directory": PROJECT_ROOT,
            "environment": _environment(env),
            "priority": PRIORITY[name],
            "autostart": "true",
            "autorestart": "true",
            "startsecs": START_SECS,
            "startretries": START_RETRIES,
            "stopsignal": STOP_SIGNAL.name.removeprefix("SIG"),
            "stopwaitsecs": STOP_WAIT_S,
            "stopasgroup": "true",
            "killasgroup": "true",
            "redirect_stderr": "true",
            "stdout_logfile": run_dir.program_log(name),
        }
    lines = ["; written by `reactive-nav up`: edits are lost at the next `up`"]
    for section, values in sections.items():
        lines += ["", f"[{section}]"]
        lines += [f"{key}={_value(str(value))}" for key, value in values.items()]
    return "\n".join(lines) + "\n"


# --- supervisord and supervisorctl ------------------------------------------------------------


def supervisorctl(run_dir: RunDir, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "supervisor.supervisorctl", "-c", str(run_dir.conf), *args],
        capture_output=True,
        text=True,
        timeout=CTL_TIMEOUT_S,
        check=False,
    )


def status(run_dir: RunDir) -> Status:
    result = supervisorctl(run_dir, "status")
    parsed = Status(result.stdout + result.stderr)
    for line in result.stdout.splitlines():
        match = STATUS_LINE.match(line)
        if match:
            pid = match["pid"]
            parsed.programs[match["name"]] = ProgramState(match["state"], pid and int(pid))
    return parsed


def start_supervisord(run_dir: RunDir) -> None:
    result = subprocess.run(
        [sys.executable, "-m", "supervisor.supervisord", "-c", str(run_dir.conf)],
        capture_output=True,
        text=True,
        timeout=CTL_TIMEOUT_S,
        check=False,
    )
    if result.returncode != 0:
        raise DeployError(f"supervisord did not start: {(result.stderr or result.stdout).strip()}")


def wait_running(run_dir: RunDir, names: Sequence[str], timeout_s: float) -> None:
    """Wait until every program of ``names`` is RUNNING; DeployError if one is FATAL or the
    wait times out, with that program's log."""
    deadline = time.monotonic() + timeout_s
    while True:
        now = status(run_dir)
        if now.all_running(names):
            return
        fatal = [n for n in names if now.state(n) == "FATAL"]
        if fatal:
            raise DeployError(_failure(run_dir, fatal[0], "kept exiting at start"))
        if time.monotonic() >= deadline:
            late = [n for n in names if now.state(n) != "RUNNING"]
            raise DeployError(
                f"not RUNNING after {timeout_s:.0f} s: {', '.join(late)}\n{now.text.strip()}"
            )
        time.sleep(POLL_S)


def wait_alive(deployment: Deployment, timeout_s: float) -> None:
    """Wait until every service of ``deployment`` holds its liveliness token on the router."""
    deadline = time.monotonic() + timeout_s
    session = _open_client(deployment, deadline)
    with session:
        liveliness = Liveliness(session, deployment.namespace)
        try:
            missing = liveliness.wait_for(
                deployment.services, max(0.0, deadline - time.monotonic())
            )
        finally:
            liveliness.close()
    if missing:
        raise DeployError(
            f"RUNNING but not alive on {deployment.join} after {timeout_s:.0f} s: "
            f"{', '.join(sorted(missing))}"
        )


def _open_client(deployment: Deployment, deadline: float) -> zenoh.Session:
    """A client session of the deployment's router, retried until ``deadline`` (a router
    just started may not listen yet)."""
    while True:
        try:
            return zenoh.open(deployment.session_config())
        except zenoh.ZError as exc:
            if time.monotonic() >= deadline:
                raise DeployError(f"cannot reach the router at {deployment.join}: {exc}") from None
            time.sleep(POLL_S)


def _failure(run_dir: RunDir, name: str, what: str) -> str:
    return f"{name} {what}; the end of {run_dir.program_log(name)}:\n{run_dir.log_tail(name)}"


# --- the commands -----------------------------------------------------------------------------


def up(deployment: Deployment, run_dir: RunDir, timeout_s: float = UP_TIMEOUT_S) -> None:
    """Write the configuration, start supervisord and wait until everything runs; on failure
    stop what was started and raise DeployError."""
    pid = run_dir.supervisord_pid()
    if pid is not None:
        raise DeployError(
            f"already up in {run_dir.root} (supervisord pid {pid}): "
            f"`reactive-nav down --run-dir {run_dir.root}` first"
        )
    if len(str(run_dir.socket).encode()) > SOCKET_PATH_MAX:
        raise DeployError(f"{run_dir.socket}: longer than a unix socket path may be")
    run_dir.logs.mkdir(parents=True, exist_ok=True)
    if deployment.certs is not None and deployment.hosts_router:
        config = secure.router_config(
            deployment.certs, deployment.router_listen, deployment.namespace
        )
        secure.write(deployment.router_file(run_dir), config)
    run_dir.conf.write_text(supervisord_conf(run_dir, program_commands(deployment, run_dir)))
    start_supervisord(run_dir)
    deadline = time.monotonic() + timeout_s
    try:
        wait_running(run_dir, deployment.programs, timeout_s)
        wait_alive(deployment, max(0.0, deadline - time.monotonic()))
    except BaseException:
        down(run_dir)
        raise


def down(run_dir: RunDir) -> bool:
    """Stop every program and supervisord; whether anything was running."""
    pid = run_dir.supervisord_pid()
    if pid is None and not run_dir.socket.exists():
        return False
    children = [p.pid for p in status(run_dir).programs.values() if p.pid]
    result = supervisorctl(run_dir, "shutdown")
    if result.returncode != 0:
        if pid is None:
            return False  # a socket left by a supervisord that is gone
        log.warning("supervisorctl shutdown: %s", (result.stdout + result.stderr).strip())
    timeout_s = len(children) * STOP_WAIT_S + DOWN_MARGIN_S
    left = wait_gone([*children, *([pid] if pid else [])], timeout_s)
    if left:
        raise DeployError(f"still running {timeout_s:.0f} s after shutdown: pids {sorted(left)}")
    return True


def _run_dir_arg(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--run-dir",
        type=Path,
        default=DEFAULT_RUN_DIR,
        metavar="DIR",
        help=f"supervisord's config, socket, pidfile and logs (default {DEFAULT_RUN_DIR})",
    )
    parser.add_argument("--log-level", default="WARNING")


def up_parser(command: str) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=f"reactive-nav {command}", description=__doc__)
    parser.add_argument("--scenario", required=True, metavar="NAME|FILE")
    parser.add_argument("--clock", choices=CLOCK_MODES, default="realtime")
    parser.add_argument("--profile", choices=PROFILES, default="default")
    parser.add_argument("--namespace", default=DEFAULT_NAMESPACE)
    parser.add_argument("--port", type=int, default=DEFAULT_PORT, help="the router's port")
    parser.add_argument(
        "--host",
        default=WILDCARD_HOST,
        help=f"the address the router listens on (default {WILDCARD_HOST}: every interface; "
        f"{LOOPBACK}: this machine only)",
    )
    parser.add_argument(
        "--connect",
        metavar="ENDPOINT",
        help="join the router at ENDPOINT (another host) as clients instead of running one here",
    )
    parser.add_argument(
        "--services",
        nargs="+",
        choices=[*SERVICE_MODULES, *OPTIONAL_MODULES],
        default=list(SERVICE_MODULES),
        metavar="NAME",
        help=f"the services to run here (default all: {' '.join(SERVICE_MODULES)}; also "
        f"{', '.join(OPTIONAL_MODULES)}: to drive a ROS 2 robot, the controllers and "
        "ros2_gateway without the sim, docs/ros2.md)",
    )
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="SERVICE.NAME=VALUE",
        help="a service's parameter (repeatable)",
    )
    parser.add_argument(
        "--secure",
        type=Path,
        metavar="CERTS",
        help="TLS with mutual authentication, every service a client of the router, and an "
        "access control that lets each put only its own keys (the mixer alone drives); "
        "CERTS from `reactive-nav certs CERTS` (docs/security.md)",
    )
    parser.add_argument(
        "--clients",
        action="store_true",
        help="every service a client of the router, every message through it, as on several "
        "hosts (default on one host: peers that talk directly once the router introduced them)",
    )
    parser.add_argument(
        "--await",
        dest="awaits",
        action="append",
        default=[],
        metavar="NAME",
        help="a liveliness token the sim's clock also waits for, beside the controllers': "
        "`recorder` holds it back until a `reactive-nav watch` has joined (repeatable)",
    )
    _run_dir_arg(parser)
    return parser


def main_up(argv: Sequence[str], command: str) -> int:
    args = up_parser(command).parse_args(list(argv))
    configure_logging(args.log_level, command)
    run_dir = RunDir(args.run_dir.resolve())
    try:
        scenario_file = resolve(args.scenario).resolve()
        scenario = load_scenario(scenario_file)
        check_placement(scenario, load_robot())
        if scenario.several:
            raise ValueError(
                f"{scenario_file}: a scene of several robots ([[robots]]) runs under "
                "`reactive-nav run`, not `up`, whose deployment is one robot's"
            )
        deployment = Deployment(
            scenario_file,
            check_namespace(args.namespace),
            args.clock,
            args.profile,
            args.port,
            args.host,
            args.connect,
            tuple(n for n in (*SERVICE_MODULES, *OPTIONAL_MODULES) if n in args.services),
            tuple(args.overrides),
            None if args.secure is None else args.secure.resolve(),
            args.clients,
            tuple(args.awaits),
        )
        for name in deployment.awaits:
            if not re.fullmatch(r"\w+", name):
                raise ValueError(f"--await {name!r}: expected a name of letters, digits and _")
        deployment.check_secure()
        check_parameters(deployment.overrides, deployment.profile, deployment.services)
    except (ScenarioError, ValueError) as exc:
        print(f"reactive-nav {command}: {exc}", file=sys.stderr)
        return 2
    try:
        up(deployment, run_dir)
    except DeployError as exc:
        print(f"reactive-nav {command}: {exc}", file=sys.stderr)
        return 1
    where = f"router on {deployment.router_listen}" if deployment.hosts_router else deployment.join
    print(
        f"up: {', '.join(deployment.services)} in namespace {deployment.namespace} "
        f"({deployment.clock} clock, {deployment.profile} profile), {where}; "
        f"logs in {run_dir.logs}"
    )
    return 0


def main_status(argv: Sequence[str], command: str) -> int:
    parser = argparse.ArgumentParser(prog=f"reactive-nav {command}", description=__doc__)
    _run_dir_arg(parser)
    args = parser.parse_args(list(argv))
    configure_logging(args.log_level, command)
    run_dir = RunDir(args.run_dir.resolve())
    if run_dir.supervisord_pid() is None:
        print(f"not up: no supervisord runs in {run_dir.root}")
        return EXIT_NOT_RUNNING
    now = status(run_dir)
    print(now.text.rstrip())
    return 0 if now.programs and now.all_running(now.programs) else EXIT_NOT_RUNNING


def main_down(argv: Sequence[str], command: str) -> int:
    parser = argparse.ArgumentParser(prog=f"reactive-nav {command}", description=__doc__)
    _run_dir_arg(parser)
    args = parser.parse_args(list(argv))
    configure_logging(args.log_level, command)
    run_dir = RunDir(args.run_dir.resolve())
    try:
        stopped = down(run_dir)
    except DeployError as exc:
        print(f"reactive-nav {command}: {exc}", file=sys.stderr)
        return 1
    print(f"down: stopped everything in {run_dir.root}" if stopped else "down: nothing was up")
    return 0


COMMANDS = {"up": main_up, "status": main_status, "down": main_down}


def main(argv: Sequence[str], command: str = "status") -> int:
    if command not in COMMANDS:
        print(f"reactive-nav: {command!r} is not one of {', '.join(COMMANDS)}", file=sys.stderr)
        return 2
    return COMMANDS[command](argv, command)


if __name__ == "__main__":
    sys.exit(main(sys.argv[2:], sys.argv[1] if len(sys.argv) > 1 else "status"))
