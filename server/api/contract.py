"""``python -m server.api.contract > openapi.yaml``: the HTTP contract, from the app (``make openapi``)."""

from __future__ import annotations

import sys

from .app import create_app
from .openapi import render_yaml


def main() -> None:
    sys.stdout.write(render_yaml(create_app()))


if __name__ == "__main__":
    main()
