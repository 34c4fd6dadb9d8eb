"""Errors a user can act on. The CLI prints them as one line and exits with code 2."""
from __future__ import annotations


class MglGiError(Exception):
    """Base class: an error with a message meant for the user, not a traceback."""


class SceneError(MglGiError):
    """A scene file is malformed: names the file, the key, what was expected, what was found."""

    def __init__(self, path, key: str, expected: str, found):
        self.path, self.key, self.expected, self.found = str(path), key, expected, found
        shown = found if isinstance(found, str) and found.startswith("<") else repr(found)
        super().__init__(f"{self.path}: {key}: expected {expected}, found {shown}")


class GLContextError(MglGiError):
    """No usable OpenGL 4.3+ context: says what is missing and how to get it."""


class ShaderError(MglGiError):
    """A GLSL compile or link error, with the shader file and line."""


class SceneWarning(UserWarning):
    """A scene renders, but not usefully (nothing emits light, no objects): one line naming the file."""
