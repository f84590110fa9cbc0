"""The keyboard: space runs / pauses, `s` steps, `r` resets, Delete removes the selected obstacle,
`?` shows the help. The Help button and the commands of viser's command palette (Ctrl/Cmd+K) do
the same, so every key is also a click.

viser's own key API is the command palette: `gui.add_command(..., hotkey=...)` binds a key
(Mantine's `useHotkeys`, which ignores keys typed into inputs) for that one tab. Its keys are
letters, digits and named keys, so space, S, R, Delete and Backspace are commands; `?` (Shift+/)
is not among them, so a few lines of script (viser's `RunJavascriptMessage`, which its own plotly
support uses) turn a `?` typed outside an input into a click on the Help button.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import viser
from viser import _messages as vm


@dataclass(frozen=True)
class Key:
    """One key of the page: what it does, and the command-palette hotkeys that trigger it."""

    shown: str
    """How the help writes the key."""
    does: str
    hotkeys: tuple[str, ...]


KEYS: dict[str, Key] = {
    "run_pause": Key("space", "run / pause the robot", ("space",)),
    "step": Key("s", "one env step (while paused)", ("S",)),
    "reset": Key("r", "back to the start state", ("R",)),
    "remove": Key("Delete", "remove the selected obstacle (the one drawn or dragged last)", ("delete", "backspace")),
    "help": Key("?", "this help", ()),
}
"""What each key does; the help lists them in this order."""

MOUSE_HELP = (
    "**click the floor**: set the target (or draw, by the Draw panel's *Click sets*)",
    "**shift + drag**: a box obstacle",
    "**drag a handle**: move the target or an obstacle",
    "**Ctrl/Cmd + K**: every command",
)

HELP_BUTTON = "Help"
"""The label the `?` script looks for."""

QUESTION_MARK_SCRIPT = f"""
if (!window.__dogHelpKey) {{
  window.__dogHelpKey = true;
  document.addEventListener("keydown", (e) => {{
    const t = e.target;
    if (e.key !== "?" || (t && (t.tagName === "INPUT" || t.tagName === "TEXTAREA" || t.isContentEditable))) return;
    const b = [...document.querySelectorAll("button")].find((b) => b.textContent.trim() === "{HELP_BUTTON}");
    if (b) {{ e.preventDefault(); b.click(); }}
  }});
}}
"""


def help_markdown(extra: tuple[str, ...] = ()) -> str:
    keys = [f"**{k.shown}**: {k.does}" for k in KEYS.values()]
    return "  \n".join(["#### Keys", *keys, "#### Mouse", *MOUSE_HELP, *extra])


class Keyboard:
    """Binds the keys for one tab to the session's actions (`actions` maps a `KEYS` name to a call)."""

    def __init__(self, client: viser.ClientHandle, actions: dict[str, Callable[[], None]]) -> None:
        self.client = client
        self.commands = []
        for name, key in KEYS.items():
            for hotkey in key.hotkeys:
                command = client.gui.add_command(key.does.capitalize(), description=f"key: {key.shown}", hotkey=hotkey)
                command.on_trigger(lambda _, name=name: actions[name]())
                self.commands.append(command)
        self.help_button = client.gui.add_button(
            HELP_BUTTON, icon=viser.Icon.QUESTION_MARK, color="gray", hint="keys and mouse (or press ?)"
        )
        self.help_button.on_click(lambda _: actions["help"]())
        client.gui._websock_interface.queue_message(vm.RunJavascriptMessage(source=QUESTION_MARK_SCRIPT))

    def show_help(self, extra: tuple[str, ...] = ()) -> None:
        """The help, in a modal with a Close button."""
        with self.client.gui.add_modal("DOG Playground: keys and mouse") as modal:
            self.client.gui.add_markdown(help_markdown(extra))
            close = self.client.gui.add_button("Close", hint="close the help")
            close.on_click(lambda _: modal.close())
