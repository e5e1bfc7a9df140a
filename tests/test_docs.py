"""Generated reference pages are up to date, and the generator reads docstrings right."""

from __future__ import annotations

import pathlib

import pytest

from bipedrl import cli, config, docs
from bipedrl.env_config import PhysicsOptions

DOCS = pathlib.Path(__file__).parent.parent / "docs"


@pytest.mark.parametrize(
    ("page", "make", "command"),
    [
        ("config.md", docs.config_markdown, "python -m bipedrl.docs > docs/config.md"),
        ("cli.md", docs.cli_markdown, "python -m bipedrl.docs cli > docs/cli.md"),
    ],
)
def test_page_is_generated_from_the_code(page, make, command):
    assert (DOCS / page).read_text() == make(), f"docs/{page} is stale: run {command}"


def test_attribute_docs_reads_google_style_sections():
    described = docs.attribute_docs(config.DQNConfig)
    assert described["gamma"] == "discount per action, in ``[0, 1)``."
    assert described["target_update"].endswith("after every update).")
    # A continuation line with a colon in it stays part of its field's description.
    physics = docs.attribute_docs(PhysicsOptions)
    assert set(physics) == {
        "substeps",
        "iterations",
        "ls_iterations",
        "soles",
        "torso_contacts",
        "solver",
    }
    assert physics["torso_contacts"].endswith("until its reset.")


def test_every_config_field_is_described():
    page = docs.config_markdown()
    for line in page.splitlines():
        if line.startswith("| `env.") or line.startswith("| `dqn."):
            assert not line.rstrip().endswith("|  |"), line


def test_bench_options_reach_the_cli():
    args = cli._parser().parse_args(["bench", "--quick", "--robots", "biped4"])
    assert args.quick and args.robots == ["biped4"]
