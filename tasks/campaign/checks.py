"""Every campaign setting checked before the first episode, so that a typo fails at the door (exit 2
with the message, no run folder written) instead of as rows of episode errors."""

from __future__ import annotations

import os
from pathlib import Path

from binpick.tasks.campaign.config import CampaignConfig
from binpick.tasks.errors import CampaignError


def check_campaign(config: CampaignConfig, out: Path) -> None:
    """Resolve and build each estimator and the segmenter once, load the catalogue and the named objects,
    and check that `out` can be written; raise CampaignError with what is wrong and what is expected."""
    from binpick.perception.errors import EstimatorError

    settings = config.settings  # checked when made (tasks.settings): what needs loading is checked here
    if settings.catalogue is not None:
        from binpick.objects.catalogue import load_catalogue
        from binpick.objects.errors import CatalogueError

        try:
            catalogue = load_catalogue(settings.catalogue)
            for name in catalogue.names:  # every part builds (mesh, units, collision): or fail here
                _ = catalogue.model(name).collision_parts
        except CatalogueError as error:
            raise CampaignError(str(error)) from None
    for ref in config.refs:
        try:
            ref.create()
        except EstimatorError as error:
            raise CampaignError(str(error)) from None
        except Exception as error:  # a plug-in that cannot be built: the campaign would only record it
            raise CampaignError(
                f"estimator '{ref}' cannot be built: {type(error).__name__}: {error}"
            ) from None
    if settings.object_names:
        from binpick.objects.errors import BinpickError
        from binpick.sim.config import SceneConfig
        from binpick.sim.scene import object_model

        scene_config = SceneConfig(object_names=settings.object_names, catalogue=settings.catalogue)
        for name in sorted(set(settings.object_names)):
            try:
                object_model(scene_config, name)
            except BinpickError as error:
                raise CampaignError(f"object_names: {error}") from None
    from binpick.perception.errors import SegmenterError
    from binpick.perception.segmentation.segmenter import create as create_segmenter

    try:
        create_segmenter(settings.segmenter)
    except SegmenterError as error:
        raise CampaignError(str(error)) from None
    check_writable(out)


def check_writable(out: Path) -> None:
    """`out` is a folder this process can create and write into."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise CampaignError(f"--out {out} exists and is not a folder")
    existing = out
    while not existing.exists():
        existing = existing.parent
    if not os.access(existing, os.W_OK | os.X_OK):
        raise CampaignError(f"--out {out}: cannot write into {existing}")
