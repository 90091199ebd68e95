"""The epipolar weight over training (docs/decisions.md): off for ``warmup_epochs``, then on, optionally ramped."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class EpipolarSchedule:
    """weight(epoch) = 0 before ``warmup_epochs``; then ``weight`` x min(1, (epoch - warmup) / ramp_epochs)
    (a step when ``ramp_epochs`` is 0). ``warmup_epochs=None`` never switches it on (HyKey-noPE). ``epoch``
    may be fractional (epoch + progress within it), so a ramp is smooth over steps."""

    weight: float = 0.25
    warmup_epochs: float | None = 5
    ramp_epochs: float = 0.0

    def __call__(self, epoch: float) -> float:
        if self.warmup_epochs is None or epoch < self.warmup_epochs:
            return 0.0
        if self.ramp_epochs <= 0:
            return self.weight
        return self.weight * min(1.0, (epoch - self.warmup_epochs) / self.ramp_epochs)
