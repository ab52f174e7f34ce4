"""Run logging: the MCAP logger (TorchRL ``Logger``), Foxglove scenes, recovery, progress bar.

Named ``logger`` rather than ``logging`` so that running a file of the package as a script
(``python codriver/train.py`` puts ``codriver/`` on ``sys.path``) cannot shadow the standard
library's ``logging``. Recovery of a killed file: ``codriver.logger.recover.recover_mcap``.
"""

from codriver.logger.mcap_logger import MCAPLogger, git_revision, install_sigterm_exit
from codriver.logger.progress import TrainProgress
from codriver.logger.reader import Series, read_attachments, read_messages, read_metadata, read_scalars
from codriver.logger.scenes import write_scene_file

__all__ = [
    "MCAPLogger",
    "Series",
    "TrainProgress",
    "git_revision",
    "install_sigterm_exit",
    "read_attachments",
    "read_messages",
    "read_metadata",
    "read_scalars",
    "write_scene_file",
]
