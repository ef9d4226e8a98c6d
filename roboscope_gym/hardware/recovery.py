"""Guides for the guided recovery after a hardware stop (`UrBackend.recover`): one shows a step and
waits for the user's confirmation, or raises `RecoveryAborted`."""

from __future__ import annotations


class RecoveryAborted(RuntimeError):
    """The user gave up the recovery (the session ends; everything saved stays)."""


class TerminalGuide:
    """Steps on the terminal: Enter confirms a step, q aborts."""

    def __init__(self, input_fn=input, print_fn=print):
        self._input, self._print = input_fn, print_fn

    def info(self, text: str) -> None:
        self._print(text)

    def step(self, text: str) -> None:
        self._print(text)
        try:
            answer = self._input("  [Enter] done, [q] give up: ")
        except EOFError:
            raise RecoveryAborted("no one answered the recovery's step (no terminal input)") from None
        if answer.strip().lower() in ("q", "quit", "abort"):
            raise RecoveryAborted("the recovery was given up at the user's request")


class ScriptedGuide:
    """A guide that does each step with `act(text)` (a test's operator at the teach pendant, or a
    script) and keeps every line it was shown in `lines`."""

    def __init__(self, act=None):
        self.act = act
        self.lines: list[str] = []

    def info(self, text: str) -> None:
        self.lines.append(text)

    def step(self, text: str) -> None:
        self.lines.append(text)
        if self.act is not None:
            self.act(text)
