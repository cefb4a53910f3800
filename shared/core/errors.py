"""The exceptions handmap raises on bad input: each names what is wrong and what was expected.

Services catch `HandmapError` at their boundaries (log, count, keep going); the CLI turns it into a message and a
non-zero exit code. Anything else escaping is a bug.
"""

from __future__ import annotations


class HandmapError(Exception):
    """Base class of every error caused by bad input (files, messages, parameters, arguments)."""


class UnknownHandError(HandmapError, LookupError):
    """A hand name that is neither a known hand nor a folder holding a hand."""

    def __init__(self, name: str, known: list[str]):
        self.name, self.known = name, known
        super().__init__(
            f"unknown hand {name!r}: known hands are {', '.join(known) or '(none)'}; "
            "or give the path of a folder holding hand.toml and hand.urdf"
        )


class HandFolderError(UnknownHandError):
    """A hand given by a path that is not a hand's folder: it does not exist, or holds no hand.toml."""

    def __init__(self, path: str, why: str, known: list[str]):
        super().__init__(path, known)
        HandmapError.__init__(
            self, f"hand folder {path!r} {why}; known hands by name are {', '.join(known) or '(none)'}"
        )


class HandFileError(HandmapError):
    """A hand's file is missing or unreadable."""


class UrdfError(HandmapError):
    """A URDF that does not parse or describes a model handmap cannot use."""


class HandConfigError(HandmapError):
    """A hand.toml with a missing or wrong field, or naming a joint or frame the URDF lacks."""


class JointVectorError(HandmapError, ValueError):
    """A joint vector of the wrong length or with non-finite values."""


class ParameterError(HandmapError, ValueError):
    """A mapping or service parameter outside its admissible range."""


class MessageError(HandmapError, ValueError):
    """A received message that must not be used: undecodable, wrong type or version, or bad content.

    `reason` is a short stable tag ("undecodable", "schema_version", "nonfinite", ...) under which services count
    their rejections, so that the metrics can say what was rejected without parsing log text.
    """

    def __init__(self, reason: str, detail: str):
        self.reason = reason
        super().__init__(f"{reason}: {detail}")
