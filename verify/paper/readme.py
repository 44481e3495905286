"""The ``README.md`` of a paper reproduction: how to regenerate it, the claims and consistency
tables, every figure, the failed solves and notes."""

from __future__ import annotations

import math

from verify.plan_figures import SCHEME_LABELS


def _claims_markdown(claims: list[dict]) -> str:
    lines = ["| claim | figure | status | criterion | numbers |", "|---|---|---|---|---|"]
    for c in claims:
        def cell(s):
            return str(s).replace("|", "\\|")
        mark = {"reproduced": "✅ reproduced", "not reproduced": "❌ not reproduced"}.get(c["status"], f"⚠️ {c['status']}")
        lines.append(f"| {cell(c['claim'])} | {c['figure']} | {mark} | {cell(c['criterion'])} | {cell(c['numbers'])} |")
    return "\n".join(lines)


def _consistency_markdown(checks: list[dict]) -> str:
    if not checks:
        return "None evaluated."
    lines = ["| check | status | why it must hold | numbers |", "|---|---|---|---|"]
    for c in checks:
        mark = "✅ holds" if c["status"] == "holds" else "❌ violated"
        lines.append(f"| {c['check']} | {mark} | {c['why']} | {c['numbers']} |")
    violated = sum(c["status"] == "violated" for c in checks)
    if violated:
        lines += ["", f"{violated} violated: at those points the solver stopped in a worse local optimum "
                      "than a neighbouring point's plan, which is feasible there too."]
    return "\n".join(lines)


def _bottleneck_note(summary: dict) -> str:
    """Where the phase-2 term limits R̄, a looser covert constraint (ε, P̂) cannot raise φ."""
    counts: dict[str, list[int]] = {}
    for r in summary["results"]:
        if r["status"] == "done":
            c = counts.setdefault(r["scheme"], [0, 0])
            c[0] += r["rate_bottleneck"] == "phase 2"
            c[1] += 1
    parts = ", ".join(f"{SCHEME_LABELS[s]} {c[0]} of {c[1]}" for s, c in counts.items())
    return (f"Points where phase 2 is the smaller term of R̄ (`Averatelowerbound`), so that a higher "
            f"phase-1 rate — what a larger ε or P̂ buys — cannot raise R̄: {parts}. Flat curves of a scheme "
            f"against ε or P̂ come from this, not from the solver (`rate_bottleneck` in paper.json).")


def _header(summary: dict) -> str:
    """How to regenerate, what it cost, the base scenario and the sweeps."""
    prov = summary["provenance"]
    git, m, base = prov["git"], prov["machine"], summary["base_scenario"]
    sweeps = "\n".join(f"- {s['figure']}: {s['label']} in {{{', '.join(f'{v:g}' for v in s['values'])}}}"
                       for s in summary["sweeps"])
    over = (" with " + " ".join(f"--set {o}" for o in summary["overrides"])) if summary["overrides"] else ""
    return f"""# The paper's Figs. 2–8, reproduced

Regenerate with:

```bash
{summary['command_line']}
```

{summary['solves']} solves (Prop, Ben1, Ben2 at every point) took {summary['wall_s']:.0f} s wall on
{m.get('cpu_count')} cores ({summary['executor']} executor){over}. Base scenario: the paper's Table 2 as
`docs/model.md` reads it (T = {base['T']:g} s, N1 = N2 = {base['N1']},
ψ = {10 * math.log10(base['psi']):g} dB, B = {base['B']:g} Hz).
Commit `{git.get('commit')}`{' (with local changes)' if git.get('dirty') else ''}.

The paper prints no axis values for Figs. 5–8; the sweeps are ours:

{sweeps}
"""


def _figures_section(summary: dict) -> str:
    Ts = ', '.join(f'{t:g}' for t in summary['convergence_T'])
    return f"""## Figures

Data behind every figure: `data/*.csv`; every solve with its metrics, trace and starts: `paper.json`.

### Fig. 2 — convergence
![Fig. 2](fig02_convergence.png)

Prop's curve is the AO run of the start Prop kept (Prop runs several starts: Ben2's solution,
Ben1's solutions, the source bow and orbit grafts — docs/model.md §8.6); its iteration 0 is that start's value.

### Fig. 3 — Prop's trajectory and source power for T ∈ {{{Ts}}} s
![Fig. 3](fig03_trajectory_power_T.png)

### Fig. 4 — trajectory and powers per scheme
![Fig. 4](fig04_trajectory_power_schemes.png)
![Fig. 4c](fig04c_relay_power_schemes.png)

### Fig. 5 — φ against ε
![Fig. 5](fig05_phi_vs_eps.png)

### Fig. 6 — φ (and α) against T
![Fig. 6](fig06_phi_vs_T.png)

The paper's Fig. 6 shows "two observation frequencies of W", which its model does not define
(docs/model.md §8.7): that part cannot be reproduced as stated, and this figure shows the three schemes.

### Fig. 7 — φ against P̂
![Fig. 7](fig07_phi_vs_P_J_max.png)

### Fig. 8 — φ against r_j (r_W = r_E = r_j)
![Fig. 8](fig08_phi_vs_r_j.png)
"""


def readme_markdown(summary: dict, claims: list[dict], failures: list[dict]) -> str:
    """The reproduction's README from its summary document."""
    reproduced = sum(c["status"] == "reproduced" for c in claims)
    fail_text = ("\n".join(f"- {f['scheme']} at {f['point'] or 'default'}: {f['error']}" for f in failures)
                 if failures else "None: every solve returned a feasible plan.")
    versions = ', '.join(f"{k} {v}" for k, v in summary["provenance"]['versions'].items())
    return f"""{_header(summary)}
## Claims

{reproduced} of {len(claims)} claims reproduced. Each is tested by `verify.paper.evaluate_claims`
on the solved data (criterion column); the numbers are what the test looked at.

{_claims_markdown(claims)}

## Consistency checks of the solver (not claims of the paper)

{_consistency_markdown(summary["consistency"])}

{_figures_section(summary)}
## Solves that failed

{fail_text}

## Notes

- Ben1's α is fixed at 0.5 and Ben2 flies the straight line q_I → q_F (docs/model.md §7).
- {_bottleneck_note(summary)}
- Versions: {versions}.
"""
