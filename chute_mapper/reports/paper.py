"""The paper's numbers, typed from the paper (Tables 1-3): the only numbers in the results report not measured."""

from __future__ import annotations

# policy -> (recirculation rate, throughput, recirculation amount), as printed
PAPER_TABLE1 = {
    "MARL": ("2.16% ± 2.35%", "11740.98", "259.02"),
    "DRMARL (random)": ("1.56% ± 1.45%", "11812.77", "187.23"),
    "DRMARL (with Q_CB)": ("0.56% ± 0.18%", "11932.21", "67.79"),
    "DRMARL (Q_CB refitted online)": ("", "", ""),  # not in the paper (docs/learning.md)
    "DRMARL (exhaustive)": ("0.55% ± 0.13%", "11933.68", "66.32"),
    "MARL (group-specific)": ("0.53% ± 0.14%", "11936.60", "63.40"),
}
# policy -> % improvement over MARL (Year 4): rate reduction, throughput increase, amount reduction
PAPER_TABLE2 = {"DRMARL": (79.97, 5.62, 33.64), "MARL (group-specific)": (85.42, 9.80, 40.50)}
# per group (1..21): DRMARL over MARL (Year 4), the same three columns
PAPER_TABLE3 = [
    (94.75, 31.66, 94.21), (93.19, 23.47, 92.55), (94.62, 35.69, 94.26), (93.85, 25.94, 93.85), (95.90, 19.50, 95.67),
    (90.47, 5.79, 90.44), (91.27, 5.24, 91.11), (77.22, 4.13, 77.22), (83.34, 2.49, 83.34), (85.12, 5.07, 85.12),
    (92.85, 6.97, 92.82), (84.22, 4.54, 84.59), (83.14, 15.89, 81.57), (85.53, 4.17, 86.04), (83.63, 5.51, 83.58),
    (84.24, 5.52, 84.19), (34.18, -0.99, 36.71), (57.04, -5.85, 62.34), (75.78, 4.47, 75.73), (66.59, 9.85, 64.18),
    (75.07, 5.64, 75.83),
]
