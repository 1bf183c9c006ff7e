"""deploy/kuberay/rayservice.yaml, offline: the RayService CRD schema (vendored in
``schemas/``), its cluster against the RayCluster schema, and its Serve config against
the application builder it names (``learner.serve.app:build``)."""

from __future__ import annotations

import copy
import importlib
import inspect
import re

import pytest
import yaml

from tests.deploy.test_deploy_files import RAYCLUSTER, SCHEMAS, crd_schema, manifest, schema_errors

RAYSERVICE = "ray.io_rayservices.v1.yaml"


def service() -> dict:
    return manifest("rayservice.yaml")


def test_vendored_schema_says_where_it_came_from():
    header = (SCHEMAS / RAYSERVICE).read_text().split("openAPIV3Schema:")[0]
    assert "github.com/ray-project/kuberay" in header
    assert re.search(r"commit [0-9a-f]{40}", header)


def test_rayservice_matches_the_crd_schemas():
    doc = service()
    assert (doc["apiVersion"], doc["kind"]) == ("ray.io/v1", "RayService")
    assert schema_errors(doc, crd_schema(RAYSERVICE)) == []
    cluster_spec = crd_schema(RAYCLUSTER)["properties"]["spec"]
    assert schema_errors(doc["spec"]["rayClusterConfig"], cluster_spec) == []


@pytest.mark.parametrize(
    "breakage",
    [
        lambda d: d["spec"].update(serveConfigV2=["not", "a", "string"]),
        lambda d: d["spec"].update(serveConfig=d["spec"].pop("serveConfigV2")),
        lambda d: d["spec"]["rayClusterConfig"].pop("headGroupSpec"),
    ],
    ids=["config-not-a-string", "misspelt-config", "no-head"],
)
def test_a_broken_rayservice_is_rejected(breakage):
    doc = copy.deepcopy(service())
    breakage(doc)
    assert schema_errors(doc, crd_schema(RAYSERVICE))


def test_serve_config_names_the_builder_with_arguments_it_reads():
    config = yaml.safe_load(service()["spec"]["serveConfigV2"])
    (application,) = config["applications"]
    module, _, name = application["import_path"].partition(":")
    build = getattr(importlib.import_module(module), name)
    source = inspect.getsource(build)
    for key in application["args"]:
        assert f'"{key}"' in source, f"build() does not read {key!r}"
    assert application["args"]["port"] == 50061


def test_the_head_exposes_the_front_and_every_pod_mounts_the_policies():
    doc = service()
    args = yaml.safe_load(doc["spec"]["serveConfigV2"])["applications"][0]["args"]
    cluster = doc["spec"]["rayClusterConfig"]
    head = cluster["headGroupSpec"]["template"]["spec"]["containers"][0]
    assert {"containerPort": 50061, "name": "policy-grpc"} in head["ports"]
    pods = [cluster["headGroupSpec"]] + cluster["workerGroupSpecs"]
    for pod in pods:
        (container,) = pod["template"]["spec"]["containers"]
        assert any(m["mountPath"] == args["export_dir"] for m in container["volumeMounts"])
        names = [e["name"] for e in container["env"]]
        assert "MPO_SERVE_TOKEN" in names
