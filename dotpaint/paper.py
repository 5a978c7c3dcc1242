"""The paper's published results, for comparison (RMSE of the dot positions, cm): T. Chaffre, K. Tudal,
S. Bertrand and L. Prevost, *Exploiting Physical Contacts for Robustness Improvement of a Dot-painting Mission by
a Micro Air Vehicle*, Tables 1 and 2.  Each row: (estimation + PTAM, estimation + ground truth, no estimation +
ground truth)."""
from __future__ import annotations

# Table 1, the flat wall: the placement angle gamma (deg) -> the row
TABLE_1 = {0: (8.09, 5.67, 4.81), 10: (15.71, 4.67, 15.79), -10: (15.51, 7.71, 14.49),
           15: (22.68, 7.71, 18.89), -15: (23.37, 11.49, 17.34)}
# Table 2, three-segment walls: the built-in scenario -> the row
TABLE_2 = {"wall3-m10-0-p10": (3.74, 4.96, 4.68), "wall3-m15-0-p15": (6.75, 5.91, 4.59),
           "wall3-p10-0-p10": (7.70, 5.85, 5.03), "wall3-m10-0-m10": (5.01, 5.72, 4.63)}
TABLE_2_ANGLES = {"wall3-m10-0-p10": "−10, 0, +10", "wall3-m15-0-p15": "−15, 0, +15",
                  "wall3-p10-0-p10": "+10, 0, +10", "wall3-m10-0-m10": "−10, 0, −10"}
ESTIMATION_PTAM, ESTIMATION_GT, NONE_GT = range(3)  # the columns
