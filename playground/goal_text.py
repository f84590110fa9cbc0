"""The "Describe the goal" box: a sentence turned into a goal spec by the language model the
server was started with (`--llm-base-url`, `dog_core.language`), then shown in the goal controls.

Why a mixin of its own: asking takes seconds, so it runs on its own thread while the tab keeps
planning the goal in force; the answer is checked by the goal parser, the world and the view
(`check_goal_text`: on the maze, no new obstacle over the robot, no target inside one) before it
replaces anything, and a refusal or a network error is a notification, never a dead tab. The
sentence goes only to the configured endpoint, and the recording logs the sentence and the spec.
"""

from __future__ import annotations

import threading

ASK_LABEL = "Ask the model"


class GoalTextPanel:
    """Mixed into `Session`: needs `client`, `shared`, `view`, `world`, `dims`, `state`, `closed`,
    `recording`, `env_step` and `show_error`; the view's `set_goal_spec` replans."""

    def _build_goal_text_panel(self) -> None:
        gui = self.client.gui
        self._asking = threading.Lock()
        with gui.add_folder("Describe the goal"):
            self.goal_sentence = gui.add_text(
                "Sentence", initial_value="", hint="the goal in words, e.g. 'go to the top right but avoid the middle'"
            )
            self.ask_button = gui.add_button(ASK_LABEL, hint="turn the sentence into a goal spec (a language model)")
        self.ask_button.on_click(lambda _: self.ask_for_goal(self.goal_sentence.value))

    def ask_for_goal(self, sentence: str) -> threading.Thread | None:
        """Ask on a thread of its own; the tab goes on planning its current goal meanwhile."""
        if not self._asking.acquire(blocking=False):
            self.client.add_notification(
                "Busy", "The model is still answering the last sentence.", auto_close_seconds=3.0
            )
            return None
        try:
            thread = threading.Thread(
                target=self._ask, args=(sentence,), name=f"ask-{self.client.client_id}", daemon=True
            )
            thread.start()
        except BaseException:
            self._asking.release()
            raise
        return thread

    def _ask(self, sentence: str) -> None:
        from dog_core.language import ChatClient, goal_from_text

        try:
            try:
                self.ask_button.disabled = True
                self.ask_button.label = "Asking the model..."
                obstacles = tuple(shape.to_spec() for shape in self.view.obstacles())
                state = {d: float(v) for d, v in zip(self.dims, self.state)}
                client = ChatClient(self.shared.language)
                try:
                    said = goal_from_text(sentence, self.world, client, obstacles, state, self.view.check_goal_text)
                finally:
                    client.close()
                if self.closed:  # the tab switched scene or went away while the model answered
                    return
                self.view.set_goal_spec(said.spec)
                self.recording.event(self.env_step, f"goal from text: {said.text!r} -> {said.spec} ({said.model})")
                self.client.add_notification(
                    "Goal from text", f"{said.spec}: {said.explanation}", auto_close_seconds=8.0
                )
            except Exception as e:  # noqa: BLE001 - the tab must outlive anything the model or the network does
                if not self.closed:
                    self.show_error(e)
            finally:
                if not self.closed:
                    self.ask_button.label = ASK_LABEL
                    self.ask_button.disabled = False
        finally:
            self._asking.release()
