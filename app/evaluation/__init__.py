"""Headless trials and their evaluation: the one trial function (`trials`), the bench's plan and
resume (`bench`), where trials run (`runners`: processes or Ray), a trial's numbers from its session
(`results`), the statistics (`stats`), paired comparisons (`analysis`), the reports (`report`) and
the progress bar (`progress`)."""
