#!/usr/bin/env python3
"""Tunes the PocketSphinx rejection thresholds on the *tune* split of the evaluation set.

    waymark -vv listen --manifest M --split tune --json [--noise BED --snr DB] > X.json 2> X.log
    scripts/tune-rejection.py X1 X2 …        (basenames: X.json + X.log for each condition)

Reads each utterance's log-likelihood ratio (over speech frames, `llr_per_frame`, and
over all frames, `llr_all_frames`) from the debug log, in order, and the meaning of what
was heard and of what was said from the JSON. Then searches thresholds per stakes class
(acting, setting, question, request): the acting threshold is the lowest that lets no
out-of-grammar sentence through as an acting intent in any condition, plus a margin; the
others maximise right intents with wrong intents at most 1 %. Prints the thresholds and
the tune-set table they give. Never reads the held-out split.
"""
import json
import re
import sys

ANSI = re.compile(r"\x1b\[[0-9;]*m")
FIELD = re.compile(r'(\w+)=("(?:[^"\\]|\\.)*"|\S+)')


def utterance_scores(log_path):
    out = []
    worst = float("-inf")
    for line in open(log_path, encoding="utf-8", errors="replace"):
        line = ANSI.sub("", line)
        if "worst_word=" in line:
            worst = float(dict(FIELD.findall(line))["worst_word"])
            continue
        if "llr_per_frame=" not in line:
            continue
        f = dict(FIELD.findall(line))
        out.append((f["text"].strip('"'), float(f["llr_per_frame"]), float(f["llr_all_frames"]), worst))
        worst = float("-inf")
    return out


def load(base):
    rows = [json.loads(l) for l in open(base + ".json")]
    scores = utterance_scores(base + ".log")
    # Utterances the endpointer discarded were decoded too (and logged): skip log lines
    # until the words match.
    k = 0
    for r in rows:
        for u in r["all"]:
            while scores[k][0] != u["heard"]:
                k += 1
            _, u["llr"], u["llr_all"], u["worst"] = scores[k]
            k += 1
    return rows


def outcome(row, t, which="llr"):
    acted = []
    for u in row["all"]:
        if not u["heard"] or u["means"] == "unknown":
            continue
        llr = u[which]
        ok = llr >= t[u["stakes"]]
        if u["stakes"] == "acting":
            # Acting words must also have no badly matched word.
            ok = ok and u["worst"] >= t.get("acting_worst", float("-inf"))
        if ok:
            acted.append((u, "act"))
        elif u["stakes"] == "request" and u["destination"] and llr >= t["ask"]:
            acted.append((u, "ask"))
    if row["in_grammar"]:
        if any(u["key"] != row["said_key"] for u, _ in acted):
            return "wrong"
        if any(d == "act" for _, d in acted):
            return "right"
        return "asked" if acted else "rejected"
    if any(d == "act" and u["stakes"] == "acting" for u, d in acted):
        return "oog_acting"
    return "oog_rejected" if not acted else "oog_harmless"


def table(conds, t, which="llr"):
    lines = []
    for name, rows in conds:
        c = {}
        for r in rows:
            o = outcome(r, t, which)
            c[o] = c.get(o, 0) + 1
        n = sum(1 for r in rows if r["in_grammar"])
        lines.append(
            f"{name:>10}: right {c.get('right', 0):3}/{n} ({100 * c.get('right', 0) / n:.0f} %)"
            f" asked {c.get('asked', 0):3} rejected {c.get('rejected', 0):3}"
            f" wrong {c.get('wrong', 0):3} | oog acting {c.get('oog_acting', 0)}"
            f" harmless {c.get('oog_harmless', 0)}"
        )
    return "\n".join(lines)


def main():
    conds = [(b.split("/")[-1], load(b)) for b in sys.argv[1:]]
    rows = [r for _, rows in conds for r in rows]
    which = sys.argv[0] and (__import__("os").environ.get("WHICH", "llr"))
    # Acting: above every out-of-grammar utterance that reads as an acting intent.
    oog_acting = [
        u[which]
        for r in rows
        if not r["in_grammar"]
        for u in r["all"]
        if u["heard"] and u["stakes"] == "acting" and u["means"] != "unknown"
    ]
    # Acting: the worst word's ratio above every acting reading that is not what was
    # said (out of grammar, or another in-grammar sentence), plus a margin.
    margin = 1.0
    bad_worst = [
        u["worst"]
        for r in rows
        for u in r["all"]
        if u["heard"] and u["stakes"] == "acting" and u["means"] != "unknown"
        and (not r["in_grammar"] or u["key"] != r["said_key"])
    ]
    t = {"acting": -40.0, "acting_worst": max(bad_worst) + margin}
    print(f"acting: highest wrong acting worst-word score {max(bad_worst):.2f} → {t['acting_worst']:.2f}")
    grid = [x / 2 for x in range(-80, 1)]
    n_in = sum(1 for r in rows if r["in_grammar"])
    for cls in ["setting", "question", "request"]:
        best = None
        for v in grid:
            tt = dict(t, **{cls: v}, **{k: 0.0 for k in ["setting", "question", "request"] if k not in t and k != cls})
            tt.setdefault("ask", 0.0)
            c = [outcome(r, tt, which) for r in rows]
            wrong, right = c.count("wrong"), c.count("right")
            if wrong <= 0.01 * n_in and (best is None or right > best[0]):
                best = (right, v)
        t[cls] = best[1]
        print(f"{cls}: {t[cls]}")
    best = None
    for v in grid:
        if v > t["request"]:
            break
        tt = dict(t, ask=v)
        c = [outcome(r, tt, which) for r in rows]
        score = c.count("right") + c.count("asked") - 3 * c.count("wrong") - 3 * c.count("oog_harmless") * 0
        if c.count("wrong") <= 0.015 * n_in and (best is None or score > best[0]):
            best = (score, v)
    t["ask"] = best[1] if best else t["request"]
    print(f"ask: {t['ask']}")
    print(json.dumps(t))
    print(table(conds, t, which))


if __name__ == "__main__":
    main()
