"""compose.yaml and the Dockerfiles, checked statically (no Docker engine here)."""

from __future__ import annotations

import importlib
import json
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import jsonschema
import pytest
import yaml

from shared.stack import STACK

ROOT = Path(__file__).resolve().parents[2]
COMPOSE = yaml.safe_load((ROOT / "compose.yaml").read_text())
SERVICES = {k: v for k, v in COMPOSE["services"].items() if not k.startswith("router-")}
ROUTER_OF = {"control": "router-control", "training": "router-training"}


def _compose_schema() -> dict:
    spec = importlib.util.find_spec("compose")
    if spec is None or spec.origin is None:
        pytest.fail("the compose specification schema ships in docker-compose==1.29.2 (installed --no-deps by scripts/setup)")
    return json.loads((Path(spec.origin).parent / "config" / "compose_spec.json").read_text())


def test_compose_file_validates_against_the_compose_specification():
    jsonschema.Draft201909Validator(_compose_schema()).validate(COMPOSE)


def test_a_broken_compose_file_does_fail_the_schema():
    broken = {**COMPOSE, "services": {"x": {"image": "a", "ports": "7447"}}}
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.Draft201909Validator(_compose_schema()).validate(broken)


def test_compose_runs_exactly_the_stack_services_each_with_its_module():
    assert set(SERVICES) == {s.name for s in STACK}
    for launch in STACK:
        command = SERVICES[launch.name]["command"]
        assert command[:3] == ["python", "-m", launch.module], launch.name
        assert command[3:] == list(launch.args), launch.name


@pytest.mark.parametrize("launch", STACK, ids=lambda s: s.name)
def test_each_service_runs_on_its_hosts_network_image_and_router(launch):
    svc = SERVICES[launch.name]
    assert svc["profiles"] == [launch.host]
    assert svc["networks"] == [launch.host]
    assert svc["build"]["dockerfile"] == f"docker/{launch.host}.Dockerfile"
    assert svc["environment"]["MIMIC_ROUTER"] == f"tcp/{ROUTER_OF[launch.host]}:7447"
    assert svc["depends_on"] == {ROUTER_OF[launch.host]: {"condition": "service_healthy"}}  # started first, it exits
    assert svc["healthcheck"]["test"] == ["CMD", "python", "-m", "shared.healthcheck", launch.name]


@pytest.mark.parametrize("launch", STACK, ids=lambda s: s.name)
def test_every_environment_setting_is_one_the_service_reads(launch):
    settings = importlib.import_module(launch.module + ".contract").Settings
    fields = set(settings.model_fields)
    for var in SERVICES[launch.name]["environment"]:
        assert var.startswith("MIMIC_"), var
        assert var[len("MIMIC_"):].lower() in fields, f"{launch.name} reads no setting {var}; its settings: {sorted(fields)}"


def test_routers_report_healthy_once_they_answer_and_outputs_and_policies_are_mounted():
    """Services wait for a healthy router (started first, a service exits: no router); renders go to a
    host folder; policy-inference reads the host's policies, so a new one needs no rebuild."""
    for name in ("router-control", "router-training"):
        assert COMPOSE["services"][name]["healthcheck"]["test"] == ["CMD", "python", "-m", "shared.healthcheck", "--router"]
    for name in ("simulation-nao", "simulation-jaco2"):
        assert "${MIMIC_RUNS:-./runs}:/runs" in SERVICES[name]["volumes"]
    policies = "${MIMIC_POLICIES:-./models/policies}:/opt/mimic/models/policies:ro"
    assert policies in SERVICES["policy-inference"]["volumes"]
    default = SERVICES["policy-inference"]["environment"]["MIMIC_POLICY"]
    assert default.startswith("${MIMIC_POLICY:-/opt/mimic/models/policies/")
    assert (ROOT / "models" / "policies" / default.rsplit("/", 1)[1].rstrip("}") / "policy.json").is_file()


def test_routers_are_connected_across_the_backbone():
    control, training = COMPOSE["services"]["router-control"], COMPOSE["services"]["router-training"]
    assert "backbone" in control["networks"] and "backbone" in training["networks"]
    connect = control["command"][control["command"].index("--connect") + 1]
    assert "router-training:7447" in connect


def _published_host_port(service: dict) -> int:
    """The default host port a router's container port 7447 is published on (``${VAR:-7448}:7447``)."""
    (mapping,) = [p for p in service["ports"] if str(p).endswith(":7447")]
    host = str(mapping).rsplit(":", 1)[0]
    match = re.fullmatch(r"\$\{\w+:-(\d+)\}|(\d+)", host)
    assert match, f"unreadable port mapping {mapping}"
    return int(match.group(1) or match.group(2))


def test_the_training_image_takes_torch_cpu_from_pytorchs_index_before_the_project():
    """PyPI's Linux torch is the CUDA build (several GB); the README promises torch 2.13.0 CPU."""
    lines = [ln for ln in (ROOT / "docker" / "training.Dockerfile").read_text().splitlines() if not ln.startswith("#")]
    installs = [i for i, ln in enumerate(lines) if "pip install" in ln]
    torch = [i for i in installs if "torch==2.13.0" in lines[i] and '--index-url "$TORCH_INDEX"' in lines[i]]
    project = [i for i in installs if "[training]" in lines[i]]
    assert torch and project and torch[0] < project[0]
    assert "ARG TORCH_INDEX=https://download.pytorch.org/whl/cpu" in lines


def test_the_two_pc_instructions_reach_the_training_router_where_it_is_published():
    """README and compose.yaml's header tell the control PC to connect to the training PC's router:
    at the host port the training router is published on, and only the control router connects."""
    training_port = _published_host_port(COMPOSE["services"]["router-training"])
    assert _published_host_port(COMPOSE["services"]["router-control"]) == 7447 != training_port  # one engine: no clash
    assert "--connect" not in COMPOSE["services"]["router-training"]["command"]  # it only listens
    for name, text in (("README.md", (ROOT / "README.md").read_text()), ("compose.yaml", (ROOT / "compose.yaml").read_text())):
        peers = re.findall(r"MIMIC_PEER_ROUTER=tcp/<?training-pc>?:(\d+)", text)
        assert peers, f"{name} shows no two-PC MIMIC_PEER_ROUTER"
        assert {int(p) for p in peers} == {training_port}, f"{name}: the control PC is told ports {peers}"
        assert not re.search(r"MIMIC_PEER_ROUTER=tcp/<?control-pc", text), f"{name}: the training router connects nowhere"


@pytest.mark.parametrize("dockerfile", sorted((ROOT / "docker").glob("*.Dockerfile")), ids=lambda p: p.name)
def test_every_dockerfile_copies_only_files_that_exist(dockerfile):
    for line in dockerfile.read_text().splitlines():
        if line.startswith("COPY "):
            for src in line.split()[1:-1]:
                assert (ROOT / src).exists(), f"{dockerfile.name}: COPY {src} does not exist"


def test_the_control_image_installs_no_torch():
    lines = [ln for ln in (ROOT / "docker" / "control.Dockerfile").read_text().splitlines() if not ln.startswith("#")]
    installs = [ln for ln in lines if "pip install" in ln]
    assert installs and all("[training]" not in ln and "torch" not in ln for ln in installs)
    assert any("find_spec('torch') is not None" in ln for ln in lines), "the image build must fail if torch got in"
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert not [d for d in project["dependencies"] if d.startswith("torch")]
    assert "torch==2.13.0" in project["optional-dependencies"]["training"]


@pytest.mark.parametrize("launch", [s for s in STACK if s.host == "control"], ids=lambda s: s.name)
def test_control_host_services_do_not_import_torch(launch):
    code = f"import sys, {launch.module}.service; sys.exit('torch' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], cwd=ROOT).returncode == 0


def _asks_for_realtime(name: str) -> bool:
    if name.startswith("router-"):
        from shared.router import REALTIME_PRIORITY

        return REALTIME_PRIORITY > 0
    launch = next(s for s in STACK if s.name == name)
    settings = importlib.import_module(launch.module + ".contract").Settings
    return settings.model_fields["realtime_priority"].default > 0


REALTIME = [name for name in sorted(COMPOSE["services"]) if _asks_for_realtime(name)]


def test_the_services_on_the_capture_to_command_path_ask_for_realtime_scheduling():
    assert {"router-control", "capture-replay", "motion-mapping", "balance-control", "simulation-nao"} <= set(REALTIME)
    assert "evaluation" not in REALTIME  # off the latency path: it must not preempt the ones on it


@pytest.mark.parametrize("name", REALTIME)
def test_every_container_that_asks_for_realtime_scheduling_may_have_it(name):
    """SCHED_FIFO needs CAP_SYS_NICE inside a container (shared/realtime.py)."""
    assert "SYS_NICE" in COMPOSE["services"][name].get("cap_add", []), f"{name} asks for SCHED_FIFO without CAP_SYS_NICE"


def test_the_control_image_compiles_the_planner_kernels_into_a_cache_its_user_owns():
    text = (ROOT / "docker" / "control.Dockerfile").read_text()
    env = next(ln for ln in text.splitlines() if ln.startswith("ENV "))
    cache = dict(item.split("=", 1) for item in env.split()[1:]).get("NUMBA_CACHE_DIR")
    assert cache and cache.startswith("/opt/mimic/"), "numba must cache in a known folder, not beside site-packages"
    run = text[text.index("RUN pip install"):]
    assert "TrajectoryPlanner().warm_up()" in run, "the kernels are compiled at build time"
    user = next(ln.split()[1] for ln in text.splitlines() if ln.startswith("USER "))
    assert f'chown -R {user} "$NUMBA_CACHE_DIR"' in run, "the service user must be able to recompile on another CPU"
    assert text.index("warm_up()") < text.index("chown -R") < text.index("USER "), "compiled, then handed over, then the user"
