"""Campaigns: seeded closed-loop pick evaluations of several estimators on the same scenes, run in
parallel and resumable, with a summary, plots, overlays and an HTML report in one run folder."""

from binpick.tasks.campaign.config import CampaignConfig, CampaignError
from binpick.tasks.campaign.runner import run_campaign

__all__ = ["CampaignConfig", "CampaignError", "run_campaign"]
