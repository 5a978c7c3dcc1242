"""The command reference page is what the parsers say (regenerate it with ``python -m tools.cli_reference``)."""
from tools.cli_reference import PAGE, render


def test_the_cli_reference_page_matches_every_parser():
    assert PAGE.read_text() == render(), "docs/cli-reference.md is stale: run python -m tools.cli_reference"
