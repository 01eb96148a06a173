"""``stowbot certs init|show`` (secure mode's certificates) and ``stowbot security check`` (a
secure stack started and probed: who can connect, whose commands arrive, who reads truth)."""

from __future__ import annotations

import json
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Annotated

import typer
import zenoh
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from cli.errors import config_errors
from cli.stack import Stack
from cli.status import alive_services
from services.arm.messages import ArmReply
from services.bus import keys
from services.bus.codec import encode
from services.bus.config import BusConfig, BusError, Mode, open_session
from services.bus.latest import Latest
from services.bus.messages import Ack, JointState, JointTargets, SimTruth, TruthRequest
from services.bus.rpc import RpcError, call
from services.robots.fetch import FETCH
from services.security.certs import CertError, check_folder, describe, init_certs
from services.security.policy import ROLES

console = Console()
certs_app = typer.Typer(no_args_is_help=True, help="Certificates of secure mode.")
security_app = typer.Typer(no_args_is_help=True, help="Secure mode: prove what it enforces.")


@certs_app.command("init")
def certs_init(
    directory: Annotated[Path, typer.Argument(help="Folder for the CA and the role certificates.")],
    host: Annotated[
        list[str] | None,
        typer.Option(
            "--host",
            help="A host name or IP address the router is reached at, beyond localhost and "
            "127.0.0.1 (repeatable).",
        ),
    ] = None,
    days: Annotated[int, typer.Option(min=1, help="Validity in days.")] = 365,
    force: Annotated[bool, typer.Option(help="Replace the certificates already there.")] = False,
) -> None:
    """Make a local certificate authority and one certificate per role in DIRECTORY."""
    try:
        files = init_certs(directory, hosts=host or [], days=days, force=force)
    except (CertError, ValueError) as exc:
        console.print(f"[bold red]error:[/] {escape(str(exc))}", highlight=False)
        raise typer.Exit(2) from None
    console.print(
        f"wrote {len(files)} files to {directory}: ca.pem, ca.key and a certificate and key "
        f"for each of {len(ROLES)} roles ({', '.join(ROLES)}); keys are readable by you only",
        highlight=False,
    )
    console.print(
        f"use them with `stowbot up --secure {directory}` and `export "
        f"STOWBOT_SECURE={directory}` for the CLI (the operator role)",
        highlight=False,
    )


@certs_app.command("show")
def certs_show(
    directory: Annotated[Path, typer.Argument(help="A folder made by `stowbot certs init`.")],
    as_json: Annotated[bool, typer.Option("--json", help="JSON for scripts.")] = False,
) -> None:
    """Each role's certificate: its name, the hosts it serves, expiry, whether the CA signed it."""
    with config_errors():
        infos = describe(directory)
    if as_json:
        rows = [{**asdict(i), "not_after": i.not_after.isoformat()} for i in infos]
        typer.echo(json.dumps(rows, indent=2))
        return
    table = Table(title=f"certificates in {directory}", title_justify="left")
    for col in ("role", "common name", "hosts", "expires", "CA"):
        table.add_column(col, overflow="fold")
    for i in infos:
        table.add_row(
            i.role,
            i.common_name,
            ", ".join(i.hosts),
            f"{i.not_after:%Y-%m-%d}",
            "[green]yes[/]" if i.signed_by_ca else "[red]no[/]",
        )
    console.print(table)


# --- the check ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Finding:
    claim: str
    ok: bool
    evidence: str


DENY_WAIT_S = 3.0  # how long a dropped command or a denied query is waited for
HEAD = FETCH.head_joints[0]


class _Joints(Latest[JointState]):
    """The latest joint state, read by joint name."""

    def __init__(self, session: zenoh.Session) -> None:
        super().__init__(session, keys.joint_state(), JointState)

    def get(self, name: str, timeout_s: float = 30.0) -> float:  # type: ignore[override]
        state = super().get(timeout_s)
        return dict(zip(state.names, state.positions, strict=True))[name]

    def wait_for(self, name: str, target: float, timeout_s: float, tol: float = 0.02) -> float:
        deadline = time.monotonic() + timeout_s
        while (q := self.get(name)) is not None and abs(q - target) > tol:
            if time.monotonic() > deadline:
                break
            time.sleep(0.1)
        return q


def _raw_client(endpoint: str, ca: Path | None = None) -> zenoh.Session:
    """A client with no certificate of its own (only the CA, to trust the router), or a plain
    one: what an outsider would try."""
    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"client"')
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("connect/endpoints", json.dumps([endpoint]))
    if ca is not None:
        cfg.insert_json5("transport/link/tls/root_ca_certificate", json.dumps(str(ca)))
    return zenoh.open(cfg)


def _cannot_connect(open_it: Callable[[], zenoh.Session]) -> tuple[bool, str]:
    try:
        session = open_it()
    except (zenoh.ZError, BusError) as exc:
        why = str(exc).split("): ", 1)[-1].split(" at ")[0].rstrip("! ")
        return True, f"refused ({why})"
    session.close()
    return False, "connected"


def _query(session: zenoh.Session, key: str, request, reply_type) -> tuple[bool, str]:
    """(answered, what came back)."""
    t0 = time.monotonic()
    try:
        reply = call(session, key, request, reply_type, timeout_s=DENY_WAIT_S)
    except RpcError as exc:
        return False, f"{key}: no reply ({exc.code}, after {time.monotonic() - t0:.2f} s)"
    return True, f"{key}: {type(reply).__name__} in {time.monotonic() - t0:.2f} s"


def probe(certs: Path, endpoint: str, say: Callable[[Finding], None]) -> list[Finding]:
    """The checks against a secure stack (router, sim host, arm service) at ``endpoint``."""
    findings: list[Finding] = []

    def found(claim: str, ok: bool, evidence: str) -> None:
        findings.append(Finding(claim, ok, evidence))
        say(findings[-1])

    def config(folder: Path, role: str) -> BusConfig:
        return BusConfig(mode=Mode.CLIENT, connect=[endpoint], secure=folder, role=role)

    def session(role: str) -> zenoh.Session:
        return open_session(config(certs, role))

    ok, ev = _cannot_connect(lambda: _raw_client(endpoint, certs / "ca.pem"))
    found("a client without a certificate cannot connect", ok, ev)
    tcp = endpoint.replace("tls/", "tcp/", 1)
    ok, ev = _cannot_connect(lambda: _raw_client(tcp))
    found("a plain TCP client cannot connect", ok, ev)
    with tempfile.TemporaryDirectory() as other:
        init_certs(Path(other))
        ok, ev = _cannot_connect(lambda: open_session(config(Path(other), "operator")))
    found("a certificate from another CA cannot connect", ok, ev)

    operator, sensor, orchestrator, evaluator = (
        session(r) for r in ("operator", "sim", "orchestrator", "evaluator")
    )
    try:
        joints = _Joints(operator)
        q0 = joints.get(HEAD)
        target = q0 + 0.6 if q0 < 0.5 else q0 - 0.6
        move = JointTargets(names=[HEAD], positions=[target], duration_s=1.0)

        sensor.put(keys.joint_targets(), encode(move))
        time.sleep(DENY_WAIT_S)
        q = joints.get(HEAD)
        found(
            "a sensor-role client's joint command is dropped",
            abs(q - q0) < 0.01,
            f"{HEAD} {q0:+.3f} -> {q:+.3f} rad after {DENY_WAIT_S:g} s (target {target:+.3f})",
        )
        answered, ev = _query(sensor, keys.arm_skill("stop"), Ack(), ArmReply)
        found("a sensor-role client's arm skill call is denied", not answered, ev)
        token = sensor.liveliness().declare_token(keys.alive("arm-impostor"))
        time.sleep(0.5)
        seen = [str(r.ok.key_expr) for r in operator.liveliness().get(keys.ALL_ALIVE) if r.ok]
        token.undeclare()
        found(
            "a sensor-role client cannot announce another service",
            keys.alive("arm-impostor") not in seen,
            f"{len(seen)} services alive, no arm-impostor"
            if keys.alive("arm-impostor") not in seen
            else "arm-impostor seen alive",
        )
        for role, s in (("operator", operator), ("orchestrator", orchestrator)):
            answered, ev = _query(s, keys.SIM_TRUTH, TruthRequest(), SimTruth)
            found(f"the {role}'s ground-truth query is denied", not answered, ev)
        try:
            truth = call(evaluator, keys.SIM_TRUTH, TruthRequest(), SimTruth, timeout_s=30.0)
            found(
                "the evaluator's ground-truth query is answered",
                True,
                f"{len(truth.objects)} objects at sim time {truth.sim_time_s:.1f} s",
            )
        except RpcError as exc:
            found("the evaluator's ground-truth query is answered", False, str(exc))

        orchestrator.put(keys.joint_targets(), encode(move))
        q = joints.wait_for(HEAD, target, 15.0)
        found(
            "the orchestrator's joint command is carried out",
            abs(q - target) <= 0.02,
            f"{HEAD} {q0:+.3f} -> {q:+.3f} rad (target {target:+.3f}), from the joint state",
        )
        answered, ev = _query(orchestrator, keys.arm_skill("stop"), Ack(), ArmReply)
        found("the orchestrator's arm skill call is answered", answered, ev)
    finally:
        for s in (operator, sensor, orchestrator, evaluator):
            s.close()
    return findings


def _wait_alive(session: zenoh.Session, names: tuple[str, ...], timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while True:
        seen = {service for _, service in alive_services(session, 1.0)}
        if set(names) <= seen:
            return
        if time.monotonic() > deadline:
            missing = ", ".join(sorted(set(names) - seen))
            raise RuntimeError(f"the secure stack did not come up in {timeout_s:g} s: {missing}")
        time.sleep(0.5)


@security_app.command("check")
def check(
    certs: Annotated[
        Path | None,
        typer.Option(help="Certificate folder to check (default: a fresh one, made and removed)."),
    ] = None,
    scene: Annotated[str, typer.Option(help="The sim host's scene.")] = "home_tidyup",
    log_dir: Annotated[Path, typer.Option(help="Where the stack's processes log.")] = Path(
        "runs/security-check"
    ),
    as_json: Annotated[bool, typer.Option("--json", help="JSON for scripts.")] = False,
) -> None:
    """Start a secure stack (router, sim host, arm) and prove, line by line, what it enforces."""
    with tempfile.TemporaryDirectory() as tmp:
        folder = certs or Path(tmp)
        if certs is None:
            init_certs(folder)
        with config_errors():
            check_folder(folder)
        stack = Stack(
            ("arm",),
            scene=scene,
            seed=None,
            realtime_factor=1.0,
            log_dir=log_dir,
            secure=folder,
            role="operator",
        )
        findings: list[Finding] = []

        def say(f: Finding) -> None:
            if not as_json:
                mark = "[green]PASS[/]" if f.ok else "[red]FAIL[/]"
                console.print(f"{mark} {f.claim}")
                console.print(f"     [dim]{f.evidence}[/]", highlight=False)

        try:
            with stack:
                where = f"{stack.endpoint} (router, sim, arm)"
                with console.status(f"starting a secure stack on {where}"):
                    _wait_alive(stack.session, ("sim", "arm"), 180.0)
                    # The sim host steps once its scene has settled and rendered a first
                    # frame (a minute on a busy machine): wait for its joint state here.
                    with _Joints(stack.session) as first:
                        first.get(HEAD, timeout_s=180.0)
                findings = probe(folder, stack.endpoint, say)
        except RuntimeError as exc:
            console.print(
                f"[bold red]error:[/] {escape(str(exc))}; logs in {log_dir}", highlight=False
            )
            raise typer.Exit(1) from None
    passed = sum(f.ok for f in findings)
    if as_json:
        typer.echo(json.dumps([asdict(f) for f in findings], indent=2))
    else:
        console.print(f"{passed} of {len(findings)} checks passed")
    raise typer.Exit(0 if passed == len(findings) else 1)
