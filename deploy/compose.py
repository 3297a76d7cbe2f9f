"""Read a docker-compose file into the hosts a swarm run starts (one source of truth).

:func:`load_compose` parses and validates the file (variable interpolation as compose does
it: ``$VAR``, ``${VAR}``, ``${VAR:-default}``, ``${VAR-default}``, ``$$``);
:func:`plan_hosts` turns it into one :class:`HostPlan` per container compose would start
(scaled services give ``<project>-<service>-<N>``), with the command line to run on this
machine. Two kinds of service are understood:

- ``build:`` services (our image, ``ENTRYPOINT ["v2v"]``): the command runs as ``v2v ...``;
- ``image: eclipse/zenoh:*`` routers (``zenohd -c FILE``): played by ``v2v router --config
  FILE`` with the same json5 file, found through the service's volume mounts; a file with
  TLS (secure mode) by ``v2v router --secure --certs DIR --acl FILE`` (:func:`zenohd_config_argv`).

Each service's ``networks:`` are kept in order (a host gets one interface per network), and
its ``sysctls:`` are applied in its host's network namespace, as the Docker engine does; only
namespaced ``net.*`` keys are accepted (any other key would change the whole machine).

Container paths in arguments and ``-c`` files are mapped back through the volumes.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import yaml

ZENOH_IMAGE = "eclipse/zenoh"
_VAR_RE = re.compile(r"\$(?:\$|\{(?P<b>[A-Za-z_][A-Za-z0-9_]*)(?P<op>:?-)?(?P<d>[^}]*)\}|(?P<n>[A-Za-z_][A-Za-z0-9_]*))")


class ComposeError(ValueError):
    """The compose file is not one this runner can play (message names service and field)."""


def interpolate(text: str, env: dict[str, str]) -> str:
    """Compose-style variable interpolation of one string."""
    def sub(m: re.Match) -> str:
        if m.group(0) == "$$":
            return "$"
        name = m.group("b") or m.group("n")
        op, default = m.group("op"), m.group("d") or ""
        value = env.get(name)
        if op == ":-" and not value:
            return default
        if op == "-" and value is None:
            return default
        return value or ""
    return _VAR_RE.sub(sub, text)


def _interp_tree(v: Any, env: dict[str, str]) -> Any:
    if isinstance(v, str):
        return interpolate(v, env)
    if isinstance(v, list):
        return [_interp_tree(x, env) for x in v]
    if isinstance(v, dict):
        return {k: _interp_tree(x, env) for k, x in v.items()}
    return v


@dataclass(frozen=True)
class Mount:
    """A bind mount: ``source`` on this machine (absolute) at ``target`` in the container."""

    source: Path
    target: str
    read_only: bool = False


@dataclass(frozen=True)
class ServiceSpec:
    """One compose service, as far as the runner needs it."""

    name: str
    image: str | None
    built: bool
    """Our image: built by this service or by another service of the file."""
    entrypoint: tuple[str, ...] | None
    command: tuple[str, ...]
    environment: dict[str, str]
    hostname: str | None
    mounts: tuple[Mount, ...]
    depends_on: tuple[str, ...]
    restart: str
    profiles: tuple[str, ...]
    ports: tuple[str, ...]
    healthcheck: dict | None
    networks: tuple[str, ...] = ("default",)
    """The networks it joins, in order (compose: ``default`` when none is named)."""
    sysctls: tuple[tuple[str, str], ...] = ()
    """``net.*`` kernel settings of its network namespace (compose ``sysctls:``)."""

    @property
    def is_zenoh_router(self) -> bool:
        return (self.image or "").split(":")[0] == ZENOH_IMAGE and not self.built

    def host_path(self, container_path: str) -> Path | None:
        """The file on this machine a container path refers to (through a mount), or None."""
        for m in self.mounts:
            t = m.target.rstrip("/")
            if container_path == t or container_path.startswith(t + "/"):
                return m.source / container_path[len(t):].lstrip("/")
        return None


@dataclass(frozen=True)
class ComposeProject:
    """A parsed compose file: its project name, directory and services."""

    name: str
    directory: Path
    services: dict[str, ServiceSpec]
    networks: tuple[str, ...] = ()


RESTART_POLICIES = ("no", "always", "on-failure", "unless-stopped")


def _str_tuple(v: Any, where: str) -> tuple[str, ...]:
    if v is None:
        return ()
    if isinstance(v, str):
        return tuple(v.split())
    if isinstance(v, list) and all(isinstance(x, (str, int, float)) for x in v):
        return tuple(str(x) for x in v)
    raise ComposeError(f"{where}: expected a string or a list of strings")


def _env(v: Any, where: str) -> dict[str, str]:
    if v is None:
        return {}
    if isinstance(v, dict):
        return {str(k): "" if x is None else str(x) for k, x in v.items()}
    if isinstance(v, list):
        return dict(s.split("=", 1) if "=" in s else (s, "") for s in map(str, v))
    raise ComposeError(f"{where}: expected a mapping or a list of KEY=VALUE")


def _mounts(v: Any, directory: Path, where: str) -> tuple[Mount, ...]:
    out = []
    for item in v or []:
        if not isinstance(item, str) or ":" not in item:
            raise ComposeError(f"{where}: only short bind mounts SRC:DST[:ro] are supported, got {item!r}")
        src, dst, *mode = item.split(":")
        out.append(Mount((directory / src).resolve(), dst, "ro" in mode))
    return tuple(out)


def _service(name: str, raw: Any, directory: Path) -> ServiceSpec:
    if not isinstance(raw, dict):
        raise ComposeError(f"services.{name}: expected a mapping")
    w = f"services.{name}"
    restart = str(raw.get("restart", "no"))
    if restart not in RESTART_POLICIES and not restart.startswith("on-failure:"):
        raise ComposeError(f"{w}.restart: {restart!r} is not one of {RESTART_POLICIES}")
    if "image" not in raw and "build" not in raw:
        raise ComposeError(f"{w}: needs image or build")
    dep = raw.get("depends_on") or []
    entry = raw.get("entrypoint")
    return ServiceSpec(
        name=name, image=raw.get("image"), built="build" in raw,
        entrypoint=None if entry is None else _str_tuple(entry, f"{w}.entrypoint"),
        command=_str_tuple(raw.get("command"), f"{w}.command"),
        environment=_env(raw.get("environment"), f"{w}.environment"),
        hostname=raw.get("hostname"), mounts=_mounts(raw.get("volumes"), directory, f"{w}.volumes"),
        depends_on=tuple(dep if isinstance(dep, list) else dep.keys()),
        restart=restart, profiles=_str_tuple(raw.get("profiles"), f"{w}.profiles"),
        ports=_str_tuple(raw.get("ports"), f"{w}.ports"), healthcheck=raw.get("healthcheck"),
        networks=_networks(raw.get("networks"), f"{w}.networks"),
        sysctls=_sysctls(raw.get("sysctls"), f"{w}.sysctls"))


_SYSCTL_KEY = re.compile(r"net(\.[A-Za-z0-9_\-]+)+")


def _sysctls(v: Any, where: str) -> tuple[tuple[str, str], ...]:
    """Compose ``sysctls:`` (a mapping or a list of KEY=VALUE); only per-namespace ``net.*``
    keys, which is also all the Docker engine allows for a container with its own network."""
    pairs = _env(v, where)
    for k, x in pairs.items():
        if not _SYSCTL_KEY.fullmatch(k) or not x.strip() or "\n" in x:
            raise ComposeError(f"{where}: {k}={x!r}: only net.* keys (namespaced) with a value are supported")
    return tuple(pairs.items())


def _networks(v: Any, where: str) -> tuple[str, ...]:
    if v is None:
        return ("default",)
    names = tuple(v) if isinstance(v, (list, dict)) else None
    if not names or not all(isinstance(n, str) for n in names):
        raise ComposeError(f"{where}: expected a non-empty list (or mapping) of network names")
    return names


def _read_yaml(path: Path) -> dict:
    try:
        raw = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as e:
        raise ComposeError(f"{path}: {e}") from e
    if not isinstance(raw, dict) or not isinstance(raw.get("services"), dict):
        raise ComposeError(f"{path}: no services mapping")
    return raw


def merge_service(base: dict, over: dict) -> dict:
    """``docker compose -f base -f over`` for one service: environment and sysctls merge by key,
    volumes by target, ports and profiles add up, every other field is replaced."""
    out = dict(base)
    for k, v in over.items():
        if k in ("environment", "sysctls"):
            out[k] = {**_env(base.get(k), k), **_env(v, k)}
        elif k == "volumes":
            by_target = {str(x).split(":")[1]: x for x in [*(base.get(k) or []), *v]}
            out[k] = list(by_target.values())
        elif k in ("ports", "profiles"):
            out[k] = list(dict.fromkeys([*(base.get(k) or []), *v]))
        else:
            out[k] = v
    return out


def load_compose(path: str | Path, env: dict[str, str] | None = None,
                 overrides: tuple[str | Path, ...] = ()) -> ComposeProject:
    """Parse and validate a compose file (plus override files, as ``-f a -f b`` does),
    interpolating variables from ``env``."""
    path = Path(path).resolve()
    env = dict(env or {})
    raw = _interp_tree(_read_yaml(path), env)  # each file is interpolated, then merged
    for o in overrides:
        extra = _interp_tree(_read_yaml(Path(o).resolve()), env)
        for name, svc in extra["services"].items():
            raw["services"][name] = merge_service(raw["services"].get(name) or {}, svc or {})
    services = {n: _service(n, s, path.parent) for n, s in raw["services"].items()}
    ours = {s.image for s in services.values() if s.built and s.image}
    services = {n: replace(s, built=s.built or s.image in ours) for n, s in services.items()}
    declared = tuple(raw.get("networks") or ())
    for s in services.values():
        for d in s.depends_on:
            if d not in services:
                raise ComposeError(f"services.{s.name}.depends_on: unknown service {d!r}")
        unknown = [n for n in s.networks if n != "default" and n not in declared]
        if unknown:
            raise ComposeError(f"services.{s.name}.networks: {unknown} not declared under networks:")
    return ComposeProject(str(raw.get("name") or path.parent.name), path.parent, services, declared)


@dataclass(frozen=True)
class HostPlan:
    """One container-to-be: where it runs and what it runs."""

    service: str
    replica: int
    hostname: str
    aliases: tuple[str, ...]
    argv: tuple[str, ...]
    """Command after the ``v2v`` program (e.g. ``("router", "--config", "...")``)."""
    environment: dict[str, str] = field(default_factory=dict)
    restart: str = "no"
    networks: tuple[str, ...] = ("default",)
    sysctls: tuple[tuple[str, str], ...] = ()
    """``net.*`` settings applied in the host's namespace before the process starts."""


def v2v_argv(spec: ServiceSpec) -> tuple[str, ...]:
    """The ``v2v`` arguments that play ``spec`` on this machine (ComposeError if none do)."""
    if spec.is_zenoh_router:
        args = list(spec.command)
        out = ["router"]
        while args:
            a = args.pop(0)
            if a in ("-c", "--config") and args:
                cfg = args.pop(0)
                hp = spec.host_path(cfg)
                if hp is None:
                    raise ComposeError(f"services.{spec.name}: config {cfg} is not under a volume mount")
                out += zenohd_config_argv(spec, hp)
            elif a in ("-l", "--listen", "-e", "--connect") and args:
                out += ["--listen" if a in ("-l", "--listen") else "--connect", args.pop(0)]
            else:
                raise ComposeError(f"services.{spec.name}: zenohd argument {a!r} has no v2v router equivalent")
        return tuple(out)
    if not spec.built:
        raise ComposeError(f"services.{spec.name}: image {spec.image!r} is neither ours (build:) nor {ZENOH_IMAGE}")
    if spec.entrypoint not in (None, ("v2v",)):
        raise ComposeError(f"services.{spec.name}: entrypoint {spec.entrypoint} is not v2v")
    return tuple(str(spec.host_path(a) or a) for a in spec.command)


def zenohd_config_argv(spec: ServiceSpec, config: Path) -> list[str]:
    """``v2v router`` arguments for a zenohd json5 file: ``--config FILE``, or for a TLS
    file ``--secure --certs DIR --acl FILE`` (see :func:`deploy.secure_setup.router_argv`)."""
    import json5

    from deploy.secure_setup import router_argv

    try:
        cfg = json5.loads(config.read_text())
    except (OSError, ValueError) as e:
        raise ComposeError(f"services.{spec.name}: zenohd config {config}: {e}") from e
    try:
        return router_argv(cfg, config, spec.host_path)
    except ValueError as e:
        raise ComposeError(f"services.{spec.name}: {config}: {e}") from e


def plan_hosts(project: ComposeProject, scale: dict[str, int],
               profiles: tuple[str, ...] = ()) -> list[HostPlan]:
    """One HostPlan per container, dependencies first; services of inactive profiles skipped."""
    active = {n: s for n, s in project.services.items()
              if not s.profiles or set(s.profiles) & set(profiles)}
    order: list[str] = []

    def visit(n: str, trail: tuple[str, ...]) -> None:
        if n in trail:
            raise ComposeError(f"dependency cycle: {' -> '.join((*trail, n))}")
        if n in order or n not in active:
            return
        for d in active[n].depends_on:
            visit(d, (*trail, n))
        order.append(n)

    for n in active:
        visit(n, ())
    plans = []
    for n in order:
        s = active[n]
        count = scale.get(n, 1)
        for i in range(1, count + 1):
            container = f"{project.name}-{n}-{i}"
            hostname = s.hostname if (s.hostname and count == 1) else container
            plans.append(HostPlan(n, i, hostname, tuple(sorted({n, container} - {hostname})),
                                  v2v_argv(s), dict(s.environment), s.restart, s.networks,
                                  s.sysctls))
    return plans
