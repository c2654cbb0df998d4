"""rgbt-label's trainer: fine-tunes or trains PSTNet and MFNet in PyTorch on frames rgbt-label has
prepared (inputs and labels at the network's size, the recipe in `spec.json`), reports progress as
JSON lines on stdout, and writes checkpoints with the authors' state-dict key names.

rgbt-label runs it as `python -m rgbt_trainer RUN` (or under `torchrun`); it is not meant to be used
on its own. See docs/TRAINING.md.
"""

__version__ = "0.1.0"
