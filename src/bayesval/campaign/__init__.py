"""Monte Carlo validation campaigns (thesis §4.2, §5.2): study configs, sampling, Dask execution,
resumable storage and relative differences d_x = |x_A − x_I| / |x_I|."""

from bayesval.campaign.config import Study, StudyConfigError, load_study, loads_study, packaged_study
from bayesval.campaign.execution import CampaignError, run_campaign
from bayesval.campaign.storage import load_campaign, load_nominal, load_timeseries

__all__ = [
    "CampaignError",
    "Study",
    "StudyConfigError",
    "load_campaign",
    "load_nominal",
    "load_study",
    "loads_study",
    "packaged_study",
    "load_timeseries",
    "run_campaign",
]
