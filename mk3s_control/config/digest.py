"""A configuration as JSON-ready data, and its digest: the name of a configuration."""

from __future__ import annotations

import hashlib
import json
from typing import TYPE_CHECKING, Any

from mk3s_control.fileio import json_value

if TYPE_CHECKING:
    from mk3s_control.config.core import Config

__all__ = ["config_digest", "config_document"]


def config_document(config: Config) -> dict[str, Any]:
    """Return a configuration as JSON-ready data (TOML tables; keys left out omitted).

    Parameters
    ----------
    config : Config
        The configuration.

    Returns
    -------
    dict
        ``config.to_dict()`` with a complex pole as ``{"real": ..., "imag": ...}``.
    """
    return json_value(config.to_dict())


def config_digest(config: Config) -> str:
    """Return a short hash that names a configuration (12 hex digits).

    Parameters
    ----------
    config : Config
        The configuration.

    Returns
    -------
    str
        The first 12 hex digits of the SHA-256 of its canonical JSON
        (:func:`config_document`, keys sorted, floats in ``repr``), with
        the SHA-256 of ``[path] file``'s content when it has one (a changed
        file is another run): equal configurations give equal digests, on
        any machine.
    """
    doc = config_document(config)
    if config.path_file_sha256 is not None:
        doc["path_file_sha256"] = config.path_file_sha256
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:12]
