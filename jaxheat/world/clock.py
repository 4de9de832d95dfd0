"""A home's clock of draws, in plain numbers (no imports): what the forecasters, the draw model
and the information modes count in."""

BINS_PER_DAY = 48  # half hours
DAYS_PER_WEEK = 7  # day 0 of an episode is a Monday
WEEK_BINS = DAYS_PER_WEEK * BINS_PER_DAY  # 336 half hours: the past a home keeps
