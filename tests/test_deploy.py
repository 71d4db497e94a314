"""The Kubernetes examples under deploy/k8s: well-formed, and consistent with the service and the CLI."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

yaml = pytest.importorskip("yaml")
import typer

from seg2reg.cli.main import app
from seg2reg.service.rest.api import router
from seg2reg.service.rest.settings import ServiceSettings

ROOT = Path(__file__).resolve().parents[1]
K8S = ROOT / "deploy" / "k8s"


def _documents(name: str) -> dict[str, dict]:
    """The YAML documents of ``deploy/k8s/<name>``, by kind."""
    found = [doc for doc in yaml.safe_load_all((K8S / name).read_text()) if doc]
    assert all({"apiVersion", "kind", "metadata"} <= doc.keys() for doc in found)
    return {doc["kind"]: doc for doc in found}


def _exposed_port() -> int:
    found = re.search(r"^EXPOSE (\d+)$", (ROOT / "Dockerfile").read_text(), re.MULTILINE)
    assert found
    return int(found.group(1))


def test_the_deployment_is_readiness_gated_on_the_service_routes() -> None:
    docs = _documents("deployment.yaml")
    deployment, service = docs["Deployment"], docs["Service"]
    assert deployment["apiVersion"] == "apps/v1" and deployment["spec"]["replicas"] >= 2
    pod = deployment["spec"]["template"]
    labels = pod["metadata"]["labels"]
    assert deployment["spec"]["selector"]["matchLabels"].items() <= labels.items()
    assert service["spec"]["selector"].items() <= labels.items()
    assert deployment["spec"]["strategy"]["rollingUpdate"]["maxUnavailable"] == 0
    (container,) = pod["spec"]["containers"]
    ports = {port["name"]: port["containerPort"] for port in container["ports"]}
    assert ports == {"http": _exposed_port()}
    assert service["spec"]["ports"][0]["targetPort"] in ports
    routes = {route.path for route in router.routes}
    readiness, liveness = container["readinessProbe"]["httpGet"], container["livenessProbe"]["httpGet"]
    assert readiness == {"path": "/readyz", "port": "http"} and readiness["path"] in routes
    assert liveness["path"] == "/healthz" and liveness["path"] in routes
    requests, limits = container["resources"]["requests"], container["resources"]["limits"]
    assert requests["cpu"] == limits["cpu"]  # a whole, fixed CPU quota per replica
    env = {item["name"]: item["value"] for item in container["env"]}
    assert int(env["SEG2REG_MAX_CONCURRENT"]) == int(requests["cpu"])
    # SIGTERM after preStop's delay; the requests in progress get the shutdown timeout, all within the grace
    pre_stop = container["lifecycle"]["preStop"]["exec"]["command"]
    assert pre_stop[0] == "sleep"
    shutdown_s = float(env.get("SEG2REG_SHUTDOWN_TIMEOUT_S", ServiceSettings().shutdown_timeout_s))
    grace_s = docs["Deployment"]["spec"]["template"]["spec"]["terminationGracePeriodSeconds"]
    assert float(pre_stop[1]) + shutdown_s < grace_s


def test_the_hpa_scales_that_deployment_on_cpu() -> None:
    deployment = _documents("deployment.yaml")["Deployment"]
    hpa = _documents("hpa.yaml")["HorizontalPodAutoscaler"]
    assert hpa["apiVersion"] == "autoscaling/v2"
    target = hpa["spec"]["scaleTargetRef"]
    assert (target["kind"], target["name"]) == ("Deployment", deployment["metadata"]["name"])
    assert deployment["spec"]["replicas"] <= hpa["spec"]["minReplicas"] <= hpa["spec"]["maxReplicas"]
    (metric,) = hpa["spec"]["metrics"]
    assert metric["resource"]["name"] == "cpu" and 0 < metric["resource"]["target"]["averageUtilization"] <= 100


def test_the_ray_job_runs_a_batch_command_the_cli_accepts() -> None:
    job = _documents("ray-batch-job.yaml")["RayJob"]
    argv = shlex.split(job["spec"]["entrypoint"])
    assert argv[:2] == ["seg2reg", "batch"]
    command = typer.main.get_command(app).get_command(None, "batch")  # type: ignore[union-attr]
    context = command.make_context("batch", argv[2:])  # parses every option, runs nothing
    assert context.params["engine"] == "ray" and context.params["address"] == "auto"
    cluster = job["spec"]["rayClusterSpec"]
    mounts = {
        mount["mountPath"]
        for group in [cluster["headGroupSpec"], *cluster["workerGroupSpecs"]]
        for container in group["template"]["spec"]["containers"]
        for mount in container["volumeMounts"]
    }
    assert mounts == {"/data"} and context.params["out"] == Path("/data/layouts")
