"""The paper's evaluation protocol (Sec. III-B/C): trials, the fast-start metrics, Table III, Figs. 3-6,
videos, the bang-bang upper bound and the baseline's calibration. Imports point down: fidelity, models,
training; `transfer` builds on it."""
