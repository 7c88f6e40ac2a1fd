"""The run's log entries also as TensorBoard event files (RUN/tensorboard/): `tensorboard --logdir RUN`.

Every number of a log.jsonl entry becomes a scalar tagged KIND/KEY ("train/loss",
"validation/primary_translation_cm", "fit/fit_auxiliary_translation_cm" ...) at the entry's
iteration, so TensorBoard shows what log.jsonl holds, as it comes. log.jsonl stays the one source
of the run (curves.png and resume read it); these files are for watching.
"""

from __future__ import annotations

from pathlib import Path

from torch.utils.tensorboard import SummaryWriter


class TensorBoardEvents:
    def __init__(self, folder: Path, start: int) -> None:
        """start: the iteration the run starts from. A resumed run's first events purge (hide) those
        a stopped run wrote after its last checkpoint, as the resume drops them from log.jsonl."""
        self._writer = SummaryWriter(str(folder), purge_step=start + 1 if start else None)

    def add(self, entry: dict) -> None:
        for key, value in entry.items():
            if key not in ("kind", "iteration") and isinstance(value, (int, float)) and not isinstance(value, bool):
                self._writer.add_scalar(f"{entry['kind']}/{key}", value, entry["iteration"])
        self._writer.flush()  # on disk with its log.jsonl line, for a TensorBoard that watches the run

    def close(self) -> None:
        self._writer.close()
