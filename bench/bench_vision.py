"""Grasp classifier benchmark: the paper's adaptation experiment, speed and memory.

    python bench/bench_vision.py --data out/render/train --test out/render/test
    python bench/bench_vision.py            # no data: synthetic shapes (reported as such)
    python bench/bench_vision.py --data D --test T --arch cnn cnn:exposure-1 paper_mlp --speed-all
    python bench/bench_vision.py --data D --validate 4 --arch cnn   # choose on D only

An --arch entry NAME:PREPROCESSING runs that network on another preprocessing of the images
(e.g. cnn:exposure-1, the full view alone, or cnn:fixed-0, the path before auto-exposure) for
comparison in the same run; speed and memory are measured for the plain names (the current
preprocessing), and for NAME:PREPROCESSING entries too with --speed-all.

Trains each model (the default CNN, the paper's MLP baseline) on six objects, then adds
banana examples 20 at a time (fast adaptation) up to 120, evaluating all seven objects on
held-out views after each step: probability of the desired grasp and the correct-grasp rate.
Also inference time per frame on one thread, full retrain time on all images, fast
adaptation time, peak memory of each. Writes out/bench/vision.json and
docs/img/vision_adaptation.png; every wrong held-out image is listed per object and step
('wrong_images': its index in the held-out set, the grasp it was taken for, p) and the default
model's wrong ones at the end and after the full retrain are drawn in docs/img/vision_errors.png
(--errors).

--validate K runs the same experiment on the training pool alone, for choosing a model or
recipe without looking at the held-out views: each object's images are split into K folds
(fixed split), each fold in turn is the validation set of a run on the others; it prints the
wrong validation images per object summed over the folds (before the new object, at the end,
the worst step, after a full retrain) and writes out/bench/vision_validate.json, with every
wrong validation image (index into the pool in load order, fold, step). No speed.
An --arch entry ARCH[:PREPROCESSING]@INIT starts the CNN's features as Recipe.init says:
cnn@shapes from the backbone pretrained on procedural shapes (bench/pretrain_shapes.py),
cnn@scratch at random; plain cnn is the recipe's default (shapes). --epochs N trains every
model of the run N epochs (the recipe's own otherwise), --feature-lr F sets
Recipe.feature_lr (the feature layers' share of the learning rate) for every model of the
run, --backbone FILE is the backbone of the @shapes entries (the shipped one otherwise),
--adapt-new-weight W the CNN's AdaptRecipe.new_weight (the new examples' weight in
adaptation; likewise --adapt-new-copies K, --adapt-new-group on|off, --adapt-steps,
--adapt-lr, --adapt-anchor, --adapt-distill, --adapt-refit, --adapt-block-steps,
--adapt-block-lr, --adapt-block-batch and --adapt-logit-adjust set those AdaptRecipe fields
for the CNN), and --tag T names the validation file vision_validate_T.json:

    python bench/bench_vision.py --data D --validate 4 --arch cnn@scratch cnn --tag shapes

--steps-by full makes each step's model a FULL retrain (train_default, the recipe and seed of
the six-object model, nothing held out) on everything so far, the six objects and the new
examples shown, instead of a fast adaptation of the last (--steps-by adapt, the default); the
last step, on every image, is then also the full retrain at the end. With --validate it
prints and records ('summary') the wrong images summed over the folds at the end, at the
worst step, the new object's after the first step and the largest rise of an old object's.

--steps-by finetune makes each step's model a fine-tune of the last (trainer.finetune: every
layer trained further on everything so far, the recipe's augmentation and loss, for
--finetune-epochs N epochs at --finetune-lr-scale S times the recipe's learning rate, then the
temperature refitted): the consolidation the trainer node runs in the background after each
fast adaptation (retrain.CONSOLIDATE_EPOCHS and CONSOLIDATE_LR_SCALE are the defaults). Its
summary is that of --steps-by full; the full retrain at the end is a separate one.

--colour-jitter X trains with trainer.COLOUR_JITTER = X (the per-colour lighting jitter), to
measure it against the default in separate runs with the same folds and seed.
"""

import argparse
from dataclasses import asdict, replace
import json
import multiprocessing as mp
import os
import resource
import sys
import time

import numpy as np

TOP = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

from benchlib import machine, save_figure, write_json  # noqa: E402
NEW_OBJECT = '011_banana'
#: How each step's model is made (--steps-by): a fast adaptation, a full retrain, or a
#: fine-tune of the last model on everything so far (trainer.finetune).
STEPS_BY = ('adapt', 'full', 'finetune')
#: Sidecars of the held-out images (filled by get_data), for the montage of wrong ones.
TEST_METAS = []
# The paper's figures (Esponda & Howard 2018): p(desired grasp) before / after 20 / after 120.
PAPER = {'011_banana': {0: 0.0, 20: 0.16, 120: 0.78}, '031_spoon': {0: 0.0, 120: 0.45},
         '062_dice': {0: 0.10, 120: 0.29}}


def load_set(folder, metas=None):
    """Return (images, object names) of a dataset folder whose sidecars name the object.

    `metas`, a list, receives the sidecar (with its 'png' path) of each image loaded.
    """
    from amph_perception.vision.dataset import list_examples, load_examples
    examples = list_examples(folder)
    images, _labels, objects, skipped = load_examples(examples)
    if any(not o for o in objects):
        raise SystemExit(f'bench_vision: {folder}: some examples have no "object" in their '
                         f'JSON sidecar')
    if metas is not None:
        bad = {i for i, _ in skipped}
        metas.extend(dict(e.meta, png=e.png) for e in examples if e.id not in bad)
    return images, objects, len(skipped)


def get_data(args):
    """Return train images/objects, test images/objects and a description of the data."""
    from amph_perception.vision import synthetic
    if not args.data:
        tr = synthetic.make_set(args.per_object, 1)
        te = synthetic.make_set(max(10, args.per_object // 3), 2)
        return tr[0], tr[1], te[0], te[1], {
            'kind': 'synthetic coloured shapes (NOT rendered YCB images)',
            'train': f'{args.per_object} per object, seed 1', 'test': 'seed 2'}
    images, objects, bad = load_set(args.data)
    if args.validate:  # the training pool only; folds are made from it
        return images, objects, [], [], {'kind': 'rendered, training pool only (validation)',
                                         'train': os.path.abspath(args.data),
                                         'unreadable': bad}
    if args.test:
        t_images, t_objects, t_bad = load_set(args.test, TEST_METAS)
        return images, objects, t_images, t_objects, {
            'kind': 'rendered', 'train': os.path.abspath(args.data),
            'test': os.path.abspath(args.test), 'unreadable': bad + t_bad}
    # No separate held-out views: keep the last quarter of each object's images aside.
    objects = np.array(objects)
    keep, hold = [], []
    for obj in sorted(set(objects)):
        idx = np.flatnonzero(objects == obj)
        cut = int(round(len(idx) * 0.75))
        keep.extend(idx[:cut])
        hold.extend(idx[cut:])
    return ([images[i] for i in keep], list(objects[keep]), [images[i] for i in hold],
            list(objects[hold]), {'kind': 'rendered, split 75/25 per object',
                                  'train': os.path.abspath(args.data), 'unreadable': bad})


def per_object(model, x, y, objects):
    """Return {object: {p_desired, correct}} on held-out views."""
    from amph_perception.vision.classifier import posteriors_of
    post = posteriors_of(model, x)
    out = {}
    for obj in sorted(set(objects)):
        m = objects == obj
        bad = np.flatnonzero(m & (post.argmax(1) != y))
        out[obj] = {'p_desired': float(post[m, y[m]].mean()),
                    'correct': float((post[m].argmax(1) == y[m]).mean()), 'n': int(m.sum()),
                    'wrong': int(len(bad)),
                    # Which images (indices into the evaluated set), taken for what, at what p.
                    'wrong_images': [{'index': int(i), 'taken_for': int(post[i].argmax()),
                                      'p_taken': float(post[i].max()),
                                      'p_desired': float(post[i, y[i]])} for i in bad]}
    out['_all'] = {'correct': float((post.argmax(1) == y).mean()), 'n': int(len(y))}
    return out


def calibration_report(model, xt, yt, threshold=0.6):
    """ECE and threshold behaviour on held-out views, raw (T = 1) and as published (T)."""
    from amph_perception.vision.calibration import (expected_calibration_error,
                                                    posteriors_from_logits, reliability)
    from amph_perception.vision.classifier import logits_of, temperature_of
    views = logits_of(model, xt)
    t = temperature_of(model)
    out = {'temperature': t, 'threshold': threshold}
    for name, temp in (('raw', 1.0), ('calibrated', t)):
        post = posteriors_from_logits(views, temp)
        rel = reliability(post, yt, threshold)
        out[name] = dict(ece=expected_calibration_error(post, yt),
                         mean_confidence=float(post.max(1).mean()),
                         accuracy=float((post.argmax(1) == yt).mean()), **rel)
    return out


def experiment(arch, x, y, objs, xt, yt, objt, step, seed, epochs=None, feature_lr=None,
               steps_by='adapt', finetune_epochs=8, finetune_lr_scale=0.3):
    """Train on six objects, add the new object `step` at a time; return the curve.

    `arch` may name the features' start: 'cnn@shapes' (Recipe.init). `epochs` and
    `feature_lr`: the recipe's for both trainings (None: the recipe's own). `steps_by`:
    each step's model is a fast adaptation of the previous one ('adapt') or a full retrain
    on everything so far ('full', the same recipe and seed as the six-object model); with
    'full' the last step, on every image, is also the full retrain at the end; 'finetune':
    the previous model trained further, every layer, on everything so far
    (trainer.finetune: `finetune_epochs` epochs at `finetune_lr_scale` times the recipe's
    learning rate, the recipe's seed plus the new examples so far).
    """
    if steps_by not in STEPS_BY:
        raise ValueError(f'steps_by {steps_by!r} is not one of {STEPS_BY}')
    import torch

    from amph_perception.vision.trainer import (adapt, adapt_recipe_for, check_finetune,
                                                finetune, recipe_for, train_default,
                                                train_paper)
    if steps_by == 'finetune':
        check_finetune(finetune_epochs, finetune_lr_scale)
    torch.set_num_threads(1)
    base_mask = objs != NEW_OBJECT
    new_idx = np.flatnonzero(~base_mask)
    arch, _, init = arch.partition('@')
    recipe = recipe_for(arch)
    recipe.seed = seed
    recipe.init = init or recipe.init
    if epochs:
        recipe.epochs = epochs
    if feature_lr is not None:
        recipe.feature_lr = feature_lr

    def retrain(inputs, labels):
        if arch == 'paper_mlp':
            return train_paper(inputs, labels, recipe).model
        return train_default(inputs, labels, recipe, holdout=0).model
    t0 = time.perf_counter()
    model = retrain(x[base_mask], y[base_mask])
    base_s = time.perf_counter() - t0
    steps = [{'new_examples': 0, 'objects': per_object(model, xt, yt, objt),
              'calibration': calibration_report(model, xt, yt)}]
    old_x, old_y = x[base_mask], y[base_mask]
    adapt_times, step_cpu = [], []
    for k in range(step, len(new_idx) + 1, step):
        chunk = new_idx[k - step:k]
        t0, c0 = time.perf_counter(), time.process_time()
        if steps_by == 'adapt':
            model = adapt(model, x[chunk], y[chunk], old_x, old_y,
                          adapt_recipe_for(arch, seed + k))
        elif steps_by == 'finetune':  # every layer, on the store so far, from the last model
            model = finetune(model, np.concatenate([old_x, x[chunk]]),
                             np.concatenate([old_y, y[chunk]]), replace(recipe, seed=seed + k),
                             finetune_epochs, finetune_lr_scale).model
        else:  # the store so far: the six objects, then the new examples in the order shown
            model = retrain(np.concatenate([old_x, x[chunk]]), np.concatenate([old_y, y[chunk]]))
        adapt_times.append(time.perf_counter() - t0)
        step_cpu.append(time.process_time() - c0)
        old_x = np.concatenate([old_x, x[chunk]])
        old_y = np.concatenate([old_y, y[chunk]])
        steps.append({'new_examples': k, 'objects': per_object(model, xt, yt, objt),
                      'calibration': calibration_report(model, xt, yt)})
        print(f'  {arch}: +{k} {NEW_OBJECT}: ' + ' '.join(
            f'{o[:8]} {v["correct"]:.2f}' for o, v in steps[-1]['objects'].items()
            if o != '_all'), flush=True)
    # For comparison: a FULL retrain on everything (what the trainer does on request).
    if steps_by == 'full' and len(old_y) == len(y):  # the last step was that retrain
        full, full_s = model, adapt_times[-1]
    else:
        t0 = time.perf_counter()
        full = retrain(x, y)
        full_s = time.perf_counter() - t0
    full_eval = per_object(full, xt, yt, objt)
    print(f'  {arch}: full retrain on all: ' + ' '.join(
        f'{o[:8]} {v["correct"]:.2f}' for o, v in full_eval.items() if o != '_all'), flush=True)
    out = {'base_train_s': base_s, 'adapt_s': adapt_times, 'step_cpu_s': step_cpu,
           'steps_by': steps_by, 'steps': steps,
           'full_retrain_at_end': {'objects': full_eval, 'train_s': full_s,
                                   'calibration': calibration_report(full, xt, yt)}}
    if steps_by == 'finetune':
        out['finetune'] = {'epochs': int(finetune_epochs), 'lr_scale': float(finetune_lr_scale)}
    return out


def goals(curve):
    """Return the default model's goals and whether they are met."""
    steps = curve['steps']
    final = steps[-1]['objects']
    first = next((s for s in steps if s['new_examples'] >= 20), steps[-1])['objects']
    start = steps[0]['objects']
    drops = {o: max(0.0, max(start[o]['correct'] - s['objects'][o]['correct']
                             for s in steps)) * 100
             for o in start if o not in ('_all', NEW_OBJECT)}
    # The same drops in held-out images (1 image = 100 / n points).
    drop_images = {o: int(round(d * start[o]['n'] / 100)) for o, d in drops.items()}
    worst = min(final[o]['correct'] for o in final if o != '_all')
    full = curve['full_retrain_at_end']['objects']
    worst_full = min(full[o]['correct'] for o in full if o != '_all')
    return {
        'all_seven_correct_at_end': {'value': worst, 'goal': '>= 0.98', 'met': worst >= 0.98,
                                     'note': 'worst object after fast adaptation to 120'},
        'all_seven_correct_full_retrain': {'value': worst_full, 'goal': '>= 0.98',
                                           'met': worst_full >= 0.98,
                                           'note': 'worst object, FULL retrain on all 840'},
        'banana_correct_after_20': {'value': first[NEW_OBJECT]['correct'], 'goal': '>= 0.90',
                                    'met': first[NEW_OBJECT]['correct'] >= 0.90},
        'max_drop_other_objects_points': {'value': max(drops.values()), 'per_object': drops,
                                          'per_object_images': drop_images,
                                          'held_out_per_object': start[NEW_OBJECT]['n'],
                                          'goal': '<= 2',
                                          'met': max(drops.values()) <= 2 + 1e-9},
    }


def parse_spec(spec):
    """Return (spec, arch, preprocessing) of an --arch entry ARCH[:PREPROCESSING][@INIT].

    An @INIT (Recipe.init, e.g. 'cnn@shapes') stays on the arch ('cnn@shapes'), which
    experiment() reads; the preprocessing is '' for the current one.
    """
    from amph_perception.vision.pretrain import INITS
    base, at, init = spec.partition('@')
    arch, _, prep = base.partition(':')
    if at and init not in INITS:
        raise SystemExit(f'bench_vision: {spec}: unknown init {init!r} '
                         f'(known: {", ".join(INITS)})')
    return spec, arch + (at + init), prep


def validate(args, specs, objects, inputs, y_all):
    """Run the experiment on K folds of the training pool; return the summed wrong counts.

    `inputs` maps each spec to the preprocessed images of the pool (in `objects` order).
    """
    objs = np.array(objects)
    fold_of = np.zeros(len(objs), int)
    rng = np.random.default_rng(1)  # the split is fixed, whatever --seed
    for obj in sorted(set(objs)):
        idx = rng.permutation(np.flatnonzero(objs == obj))
        for k, part in enumerate(np.array_split(idx, args.validate)):
            fold_of[part] = k
    out = {}
    for spec, arch, _prep in specs:
        x_all = inputs[spec]
        totals = {key: {} for key in ('before', 'end', 'worst', 'full')}
        wrong_images = []
        by_step = {}  # new examples -> {object: wrong, summed over the folds}
        step_s = []  # each fold's step times (wall, CPU of the process), seconds
        for k in range(args.validate):
            train = np.flatnonzero(fold_of != k)
            train = train[np.random.default_rng(args.seed + k).permutation(len(train))]
            val = np.flatnonzero(fold_of == k)
            print(f'{spec}: validation fold {k + 1}/{args.validate}', flush=True)
            curve = experiment(arch, x_all[train], y_all[train], objs[train], x_all[val],
                               y_all[val], objs[val], args.step, args.seed, args.epochs,
                               args.feature_lr, args.steps_by, args.finetune_epochs,
                               args.finetune_lr_scale)
            steps = [s['objects'] for s in curve['steps']]
            # Every wrong validation image, as an index into the pool (load order).
            evals = [(f'+{s["new_examples"]}', s['objects']) for s in curve['steps']]
            evals.append(('full', curve['full_retrain_at_end']['objects']))
            for when, ev in evals:
                for obj in sorted(set(objs)):
                    wrong_images.extend(dict(w, index=int(val[w['index']]), fold=k, when=when,
                                             object=obj) for w in ev[obj]['wrong_images'])
            step_s.append({'base_s': curve['base_train_s'], 'wall_s': curve['adapt_s'],
                           'cpu_s': curve['step_cpu_s']})
            for s in curve['steps']:
                row = by_step.setdefault(s['new_examples'], {})
                for obj in sorted(set(objs)):
                    row[obj] = row.get(obj, 0) + s['objects'][obj]['wrong']
            for obj in sorted(set(objs)):
                wrong = {'before': steps[0][obj]['wrong'], 'end': steps[-1][obj]['wrong'],
                         'worst': max(s[obj]['wrong'] for s in steps),
                         'full': curve['full_retrain_at_end']['objects'][obj]['wrong']}
                for key, n in wrong.items():
                    totals[key][obj] = totals[key].get(obj, 0) + n
        summary = validation_summary(by_step, totals)
        out[spec] = dict(totals, n_per_object={o: int((objs == o).sum()) for o in set(objs)},
                         wrong_images=wrong_images, by_step=by_step, summary=summary,
                         steps_by=args.steps_by, step_s=step_s)
        print(f'\n{spec}: wrong validation images per object, summed over '
              f'{args.validate} folds (before / end / worst step / full retrain)')
        for obj in sorted(set(objs)):
            print(f'  {obj:18s} ' + ' / '.join(f'{totals[key][obj]:3d}' for key in totals)
                  + f'   of {out[spec]["n_per_object"][obj]}')
        drop = summary['largest_drop']
        print(f'  steps by {args.steps_by}: {summary["end"]} wrong of {len(objs)} at the end, '
              f'{summary["worst_step"]} at the worst step (+{summary["worst_step_at"]}), '
              f'{summary["full"]} after the full retrain; {NEW_OBJECT} '
              f'{summary["new_after_first"]} wrong after +{summary["first_step"]}; largest drop '
              f'of an old object {drop["images"]} images ({drop["object"]}, '
              f'+{drop["at"]})')
    return out


def validation_summary(by_step, totals):
    """Return the fold sums of a validation run: wrong at the end, at the worst step, etc.

    `by_step` maps each step (new examples so far) to {object: wrong, summed over the folds};
    the worst step is the one with the most wrong after the first new examples; an old
    object's drop is its most wrong at any step less its wrong before the new object.
    """
    ks = sorted(by_step)
    step_sum = {k: sum(by_step[k].values()) for k in ks}
    worst_at = max(ks[1:] or ks, key=lambda k: (step_sum[k], k))  # once the new one is shown
    first = next((k for k in ks if k > 0), ks[-1])
    drops = {}
    for obj in by_step[ks[0]]:
        if obj != NEW_OBJECT:
            at = max(ks, key=lambda k: (by_step[k][obj], -k))
            drops[obj] = {'images': by_step[at][obj] - by_step[ks[0]][obj], 'at': at}
    worst_obj = max(sorted(drops), key=lambda o: drops[o]['images'])
    return {'end': step_sum[ks[-1]], 'worst_step': step_sum[worst_at], 'worst_step_at': worst_at,
            'full': sum(totals['full'].values()), 'first_step': first,
            'new_after_first': by_step[first].get(NEW_OBJECT, 0),
            'drops': drops, 'largest_drop': dict(drops[worst_obj], object=worst_obj)}


def _peak_rss_mb():
    """Peak resident memory of this process (VmHWM; ru_maxrss survives exec)."""
    try:
        with open('/proc/self/status') as f:
            for line in f:
                if line.startswith('VmHWM:'):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _child(task, arch, payload, queue):
    """Run one measured task in a fresh process; report time and peak memory."""
    import torch
    torch.set_num_threads(payload['threads'])
    from amph_perception.vision.classifier import GraspClassifier
    from amph_perception.vision.models import build_model
    from amph_perception.vision.preprocess import channels_of, PREPROCESSING
    from amph_perception.vision.trainer import adapt, adapt_recipe_for, recipe_for, train_default
    if 'tap_first' in payload:  # the GraspCNN option, for comparisons in one run
        from amph_perception.vision import models
        models.TAP_FIRST = bool(payload['tap_first'])
    arch, _, init = arch.partition('@')
    data = np.load(payload['npz'])
    prep = payload.get('preprocessing') or PREPROCESSING
    channels = channels_of(prep) if arch == 'cnn' else 3
    x, y = data['x'], data['y']
    base = _peak_rss_mb()
    cpu0 = time.process_time()
    out = {}
    if task == 'infer':
        net = build_model(arch, channels)
        net.preprocessing = prep
        if payload.get('no_flip'):  # one view: the cost of the mirror's second image
            net.flip_average = False
        clf = GraspClassifier(net, arch)
        img = data['frame']
        for _ in range(20):
            clf.predict(img)
        times, cpu = [], []
        for _ in range(payload['frames']):
            t0, c0 = time.perf_counter(), time.thread_time()
            clf.predict(img)
            cpu.append((time.thread_time() - c0) * 1e3)
            times.append((time.perf_counter() - t0) * 1e3)
        # Wall time suffers from the other processes on a shared machine; thread CPU less.
        out = {'median_ms': float(np.median(times)), 'p95_ms': float(np.percentile(times, 95)),
               'cpu_median_ms': float(np.median(cpu)), 'cpu_p95_ms': float(np.percentile(cpu, 95))}
    elif task == 'train':
        recipe = recipe_for(arch)
        if payload.get('recipe') == 'previous':
            _previous_recipe(recipe)
        recipe.epochs = payload.get('epochs') or recipe.epochs
        recipe.init = init or recipe.init
        t0, c0 = time.perf_counter(), time.thread_time()
        train_default(x, y, recipe, holdout=0.25)  # the trainer node's FULL retrain
        out = {'seconds': time.perf_counter() - t0, 'thread_cpu_s': time.thread_time() - c0,
               'images': int(len(y)),
               'trained_on': int(len(y) - round(0.25 * len(y))), 'epochs': recipe.epochs,
               'recipe': payload.get('recipe', 'current')}
    elif task == 'adapt':
        model = build_model(arch, channels).eval()
        n = payload['newest']
        recipes = [adapt_recipe_for(arch, seed) for seed in (0, 1)]
        for recipe in recipes if arch != 'paper_mlp' else ():  # the --adapt-* flags (CNN)
            for name, value in (payload.get('adapt_options') or {}).items():
                setattr(recipe, name, value)
        t0 = time.perf_counter()
        adapt(model, x[-n:], y[-n:], x[:-n], y[:-n], recipes[0])
        cold = time.perf_counter() - t0
        t0 = time.perf_counter()  # the trainer node is a long-running process: warm
        adapt(model, x[-n:], y[-n:], x[:-n], y[:-n], recipes[1])
        out = {'seconds': time.perf_counter() - t0, 'cold_seconds': cold, 'new_examples': n,
               'old_examples': int(len(y) - n), 'recipe': asdict(recipes[1])}
    peak = _peak_rss_mb()
    out.update(peak_rss_mb=peak, increase_mb=peak - base,
               cpu_s=time.process_time() - cpu0, load_average=os.getloadavg()[0])
    queue.put(out)


def _previous_recipe(recipe):
    """Undo this version's speed-ups in this process: the recipe measured before them.

    Before: Tensor.std for the colour spread (~6x slower on CPU than the mean of squares),
    convolutions on contiguous (not channels-last) tensors and torch's affine_grid for the
    augmentation's sampling grid (not the separable one); the same 40 epochs.
    """
    import torch

    from amph_perception.vision import models, trainer
    models._mean_std = lambda x: (x.mean(dim=(2, 3)), x.std(dim=(2, 3)))
    trainer._has_conv = lambda model: False
    trainer._affine_grid = lambda theta, shape: torch.nn.functional.affine_grid(
        theta, list(shape), align_corners=False)
    recipe.epochs = 40


def measure(task, arch, payload):
    """Run `_child` in a spawned process and return its report."""
    ctx = mp.get_context('spawn')
    queue = ctx.Queue()
    proc = ctx.Process(target=_child, args=(task, arch, payload, queue))
    proc.start()
    result = queue.get(timeout=900)
    proc.join()
    return result


def plot(result, path):
    """Plot p(desired grasp) per object and step for each model, beside the paper."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    archs = list(result['models'])
    fig, axes = plt.subplots(1, len(archs), figsize=(6 * len(archs), 4.5), squeeze=False)
    for ax, arch in zip(axes[0], archs):
        steps = result['models'][arch]['steps']
        ks = [s['new_examples'] for s in steps]
        objs = [o for o in steps[0]['objects'] if o != '_all']
        for i, obj in enumerate(objs):
            line, = ax.plot(ks, [s['objects'][obj]['p_desired'] for s in steps], 'o-',
                            label=obj, lw=2.5 if obj == NEW_OBJECT else 1.2)
            if obj in PAPER:
                px = sorted(PAPER[obj])
                ax.plot(px, [PAPER[obj][k] for k in px], 'x--', color=line.get_color(),
                        alpha=0.6, label=f'{obj} (paper)')
        prep = result['models'][arch].get('preprocessing', '')
        name = arch if ':' in arch or not prep else f'{arch} ({prep})'
        ax.set_title(f'{name}: p(desired grasp) on held-out views', fontsize=10)
        ax.set_xlabel(f'{NEW_OBJECT} examples added')
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
    axes[0][-1].legend(fontsize=7, loc='lower right')
    fig.suptitle(f'data: {result["data"]["kind"]}', fontsize=9)
    save_figure(fig, path, dpi=110)


def plot_errors(curve, images, metas, path, cols=6):
    """Draw every held-out image the model gets wrong at the end and after a full retrain.

    Each tile is the camera frame with its object, index and distance (sidecar), what it was
    taken for and at what probability; an image wrong at both is drawn once, marked both.
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from amph_common import GRASPS
    end = curve['steps'][-1]
    wrong = {}
    for when, ev in ((f'+{end["new_examples"]}', end['objects']),
                     ('full', curve['full_retrain_at_end']['objects'])):
        for obj, v in ev.items():
            for w in v.get('wrong_images', []):
                wrong.setdefault(w['index'], []).append((when, w))
    if not wrong:
        return 0
    rows = -(-len(wrong) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(2.3 * cols, 2.15 * rows), squeeze=False)
    for ax in axes.ravel():
        ax.axis('off')
    for ax, (i, entries) in zip(axes.ravel(), sorted(wrong.items(),
                                                     key=lambda kv: metas[kv[0]]['png'])):
        meta = metas[i]
        ax.imshow(images[i])
        dist = meta.get('distance_m')
        stand = meta.get('stand_width_m')
        said = '; '.join(f'{when}: {GRASPS[w["taken_for"]]} {w["p_taken"]:.2f}'
                         for when, w in entries)
        ax.set_title(f'{meta.get("object", "?")[4:]} #{meta.get("index", "?")}'
                     + (f' {100 * dist:.0f} cm' if dist else '')
                     + (f' st {100 * stand:.1f}' if stand else '') + f'\n{said}', fontsize=6.5)
    fig.suptitle('held-out images taken for the wrong grasp (default model)', fontsize=9)
    save_figure(fig, path, dpi=80)
    shrink_png(path)
    return len(wrong)


def shrink_png(path, limit=400_000):
    """Rewrite a PNG as 128 palette colours, optimised, scaled down until under `limit` bytes."""
    from PIL import Image
    image = Image.open(path).convert('RGB')
    while True:
        image.quantize(colors=128, method=Image.Quantize.MEDIANCUT).save(path, optimize=True)
        if os.path.getsize(path) <= limit or min(image.size) < 200:
            return os.path.getsize(path)
        image = image.resize((int(image.width * 0.85), int(image.height * 0.85)),
                             Image.Resampling.LANCZOS)


def adapt_overrides(args):
    """Return {AdaptRecipe field: value} that the --adapt-* flags set for the CNN's runs."""
    flags = {'new_weight': args.adapt_new_weight, 'new_copies': args.adapt_new_copies,
             'steps': args.adapt_steps, 'lr': args.adapt_lr, 'anchor': args.adapt_anchor,
             'distill': args.adapt_distill,
             'new_group': None if args.adapt_new_group is None else args.adapt_new_group == 'on',
             'recalibrate': args.adapt_recalibrate, 'refit': args.adapt_refit,
             'block_steps': args.adapt_block_steps, 'block_lr': args.adapt_block_lr,
             'block_batch': args.adapt_block_batch, 'logit_adjust': args.adapt_logit_adjust}
    return {name: value for name, value in flags.items() if value is not None}


def main(argv=None):
    """Run the benchmark."""
    from amph_perception.vision.trainer import REFIT
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--data', help='training pool DIR/<grasp>/<id>.png (+ .json object)')
    parser.add_argument('--test', help='held-out views (same layout); default: 25%% of --data')
    parser.add_argument('--per-object', type=int, default=120, help='synthetic images/object')
    parser.add_argument('--step', type=int, default=20, help='new-object examples per step')
    parser.add_argument('--arch', nargs='+', default=['cnn', 'paper_mlp'])
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--validate', type=int, default=0, metavar='K',
                        help='K-fold validation on --data only (no --test, no speed)')
    parser.add_argument('--speed-all', action='store_true',
                        help='also measure speed and memory of NAME:PREPROCESSING entries')
    parser.add_argument('--speed-only', action='store_true',
                        help='re-measure speed and memory only, keep the curves of --out')
    parser.add_argument('--out', default=os.path.join(TOP, 'out', 'bench', 'vision.json'))
    parser.add_argument('--plot', default=os.path.join(TOP, 'docs', 'img',
                                                       'vision_adaptation.png'))
    parser.add_argument('--errors', default=os.path.join(TOP, 'docs', 'img', 'vision_errors.png'),
                        help='montage of the wrong held-out images of the default model')
    parser.add_argument('--colour-jitter', type=float, default=None,
                        help='trainer.COLOUR_JITTER for this run (an option to measure)')
    parser.add_argument('--epochs', type=int, default=None,
                        help='epochs of every training in this run (default: the recipe\'s)')
    parser.add_argument('--feature-lr', type=float, default=None,
                        help='Recipe.feature_lr of every training (the features\' share of lr)')
    parser.add_argument('--backbone', default=None,
                        help='the backbone file of @shapes entries (default: the shipped one)')
    parser.add_argument('--adapt-new-weight', type=float, default=None,
                        help='AdaptRecipe.new_weight of the CNN\'s adaptation in this run')
    parser.add_argument('--adapt-new-copies', type=int, default=None, metavar='K',
                        help='AdaptRecipe.new_copies (augmented copies of each new example)')
    parser.add_argument('--adapt-new-group', choices=('on', 'off'), default=None,
                        help='AdaptRecipe.new_group (the new examples weigh as a class)')
    parser.add_argument('--adapt-steps', type=int, default=None, help='AdaptRecipe.steps')
    parser.add_argument('--adapt-lr', type=float, default=None, help='AdaptRecipe.lr')
    parser.add_argument('--adapt-anchor', type=float, default=None, help='AdaptRecipe.anchor')
    parser.add_argument('--adapt-distill', type=float, default=None,
                        help='AdaptRecipe.distill')
    parser.add_argument('--adapt-recalibrate', choices=('off', 'augmented'),
                        default=None, help='AdaptRecipe.recalibrate (temperature after adapt)')
    parser.add_argument('--adapt-refit', choices=REFIT,
                        default=None, help='AdaptRecipe.refit (the last block with the layer)')
    parser.add_argument('--adapt-block-steps', type=int, default=None,
                        help='AdaptRecipe.block_steps')
    parser.add_argument('--adapt-block-lr', type=float, default=None,
                        help='AdaptRecipe.block_lr')
    parser.add_argument('--adapt-block-batch', type=int, default=None,
                        help='AdaptRecipe.block_batch')
    parser.add_argument('--adapt-logit-adjust', type=float, default=None, metavar='TAU',
                        help='AdaptRecipe.logit_adjust (bias - TAU * log of the class shares)')
    parser.add_argument('--steps-by', choices=STEPS_BY, default='adapt',
                        help='each step\'s model: a fast adaptation of the last (default), '
                        'a full retrain on everything so far, or a fine-tune of the last on '
                        'everything so far')
    # The defaults are the trainer node's consolidation after each fast adaptation.
    from amph_perception.vision.retrain import CONSOLIDATE_EPOCHS, CONSOLIDATE_LR_SCALE
    parser.add_argument('--finetune-epochs', type=int, default=CONSOLIDATE_EPOCHS,
                        help='epochs of each --steps-by finetune step (default: the trainer '
                        "node's consolidation)")
    parser.add_argument('--finetune-lr-scale', type=float, default=CONSOLIDATE_LR_SCALE,
                        help='the recipe\'s learning rate times this in --steps-by finetune')
    parser.add_argument('--tag', default='',
                        help='--validate writes out/bench/vision_validate_TAG.json')
    args = parser.parse_args(argv)
    from amph_common import GRASPS
    from amph_perception.vision.trainer import check_finetune
    try:  # a bad value: one line, not a traceback
        check_finetune(args.finetune_epochs, args.finetune_lr_scale)
    except ValueError as err:
        raise SystemExit(f'bench_vision: {err}')
    adapt_options = adapt_overrides(args)
    if adapt_options:
        from amph_perception.vision import trainer as _trainer
        _adapt_recipe_for = _trainer.adapt_recipe_for
        try:  # a bad value: one line, not a traceback
            _trainer.AdaptRecipe(**adapt_options).check()
        except ValueError as err:
            raise SystemExit(f'bench_vision: {err}')

        def overridden(architecture, seed=0):
            recipe = _adapt_recipe_for(architecture, seed)
            if architecture != 'paper_mlp':
                for name, value in adapt_options.items():
                    setattr(recipe, name, value)
            return recipe
        _trainer.adapt_recipe_for = overridden
    if args.backbone:
        from amph_perception.vision import pretrain
        backbone = os.path.abspath(args.backbone)
        pretrain.default_backbone_path = lambda: backbone
    if args.colour_jitter is not None:
        from amph_perception.vision import trainer
        trainer.COLOUR_JITTER = args.colour_jitter

    from amph_perception.vision import PAPER_OBJECT_GRASPS
    from amph_perception.vision.preprocess import (check_preprocessing, PREPROCESSING,
                                                   preprocess_batch)
    images, objects, t_images, t_objects, data_info = get_data(args)
    unknown = sorted(set(objects) - set(PAPER_OBJECT_GRASPS))
    if unknown or NEW_OBJECT not in objects:
        raise SystemExit(f'bench_vision: need the seven paper objects; unknown {unknown}, '
                         f'{NEW_OBJECT} present: {NEW_OBJECT in objects}')
    objs, objt = np.array(objects), np.array(t_objects)
    y = np.array([GRASPS.index(PAPER_OBJECT_GRASPS[o]) for o in objs])
    yt = np.array([GRASPS.index(PAPER_OBJECT_GRASPS[o]) for o in objt])
    specs = [parse_spec(spec) for spec in args.arch]
    for _spec, _arch, prep in specs:
        check_preprocessing(prep or PREPROCESSING)
    inputs = {}
    for prep in sorted({p or PREPROCESSING for _s, _a, p in specs} | {PREPROCESSING}):
        inputs[prep] = (preprocess_batch(images, prep), preprocess_batch(t_images, prep))
    if args.validate:
        if args.validate < 2:
            raise SystemExit('bench_vision: --validate needs at least 2 folds')
        result = {'machine': machine(), 'data': data_info, 'folds': args.validate,
                  'validation': validate(args, specs, objects, {
                      s[0]: inputs[s[2] or PREPROCESSING][0] for s in specs}, y)}
        result['machine']['load_average_at_end'] = os.getloadavg()
        name = f'vision_validate_{args.tag}.json' if args.tag else 'vision_validate.json'
        result.update(epochs=args.epochs, feature_lr=args.feature_lr, backbone=args.backbone,
                      steps_by=args.steps_by, finetune_epochs=args.finetune_epochs,
                      finetune_lr_scale=args.finetune_lr_scale,
                      adapt_new_weight=args.adapt_new_weight, adapt_options=adapt_options)
        write_json(result, os.path.join(os.path.dirname(args.out), name))
        return 0
    x, xt = inputs[PREPROCESSING]
    # Banana examples in a fixed random order (the order the wearer would show them).
    order = np.random.default_rng(args.seed).permutation(len(y))
    x, y, objs = x[order], y[order], objs[order]
    inputs = {k: (v[0][order], v[1]) for k, v in inputs.items()}
    print(f'data: {data_info["kind"]}: {len(y)} training images, {len(yt)} held-out',
          flush=True)
    result = {'machine': machine(),
              'data': dict(data_info, n_train=int(len(y)), n_test=int(len(yt)),
                           per_object_train={o: int((objs == o).sum()) for o in set(objs)}),
              'paper': PAPER, 'models': {}, 'speed': {}, 'preprocessing': PREPROCESSING}
    if args.speed_only:
        try:
            with open(args.out) as f:
                result['models'] = json.load(f)['models']
        except (OSError, ValueError, KeyError) as err:
            raise SystemExit(f'bench_vision: --speed-only keeps the curves of --out {args.out}, '
                             f'which has none: {err}')
    for spec, arch, prep in specs if not args.speed_only else ():
        print(f'{spec}: adaptation experiment', flush=True)
        px, pxt = inputs[prep or PREPROCESSING]
        result['models'][spec] = experiment(arch, px, y, objs, pxt, yt, objt, args.step,
                                            args.seed, args.epochs, args.feature_lr,
                                            args.steps_by, args.finetune_epochs,
                                            args.finetune_lr_scale)
        result['models'][spec]['preprocessing'] = prep or PREPROCESSING
    # One file per run: two runs at once must not share (and delete) each other's inputs.
    npz = os.path.join(TOP, 'out', 'bench', f'vision_inputs_{os.getpid()}.npz')
    os.makedirs(os.path.dirname(npz), exist_ok=True)
    np.savez(npz, x=x, y=y, frame=images[0])
    for spec, arch, prep in specs:
        if (prep or '@' in arch) and not args.speed_all:
            continue
        spec_npz = npz
        if prep and prep != PREPROCESSING:
            spec_npz = os.path.join(TOP, 'out', 'bench', f'vision_inputs_{os.getpid()}_{prep}.npz')
            np.savez(spec_npz, x=inputs[prep][0], y=y, frame=images[0])
        print(f'{spec}: speed and memory', flush=True)

        def run(task, **extra):
            return measure(task, arch, dict({'npz': spec_npz, 'threads': 1,
                                             'preprocessing': prep or PREPROCESSING}, **extra))
        sp = result['speed'][spec] = {
            'preprocessing': prep or PREPROCESSING,
            'inference_1_thread': run('infer', frames=300),
            'full_retrain_1_thread': run('train', epochs=args.epochs),
            'fast_adapt_1_thread': run('adapt', newest=args.step, adapt_options=adapt_options)}
        if arch == 'cnn':  # the mirror view is a batch of 2: its cost against 1 image
            sp['inference_1_thread_no_flip'] = run('infer', frames=300, no_flip=True)
        if not prep:
            sp['full_retrain_1_thread_previous'] = run('train', recipe='previous')
            sp['full_retrain_2_threads'] = run('train', threads=2, epochs=args.epochs)
        if spec_npz != npz:
            os.unlink(spec_npz)
    result['speed']['idle_process'] = measure('idle', 'cnn', {'npz': npz, 'threads': 1})
    os.unlink(npz)
    result['machine']['load_average_at_end'] = os.getloadavg()
    result['goals_by_model'] = {spec: goals(curve) for spec, curve in result['models'].items()}
    if 'cnn' in result['models']:
        result['goals'] = goals(result['models']['cnn'])
        sp = result['speed']['cnn']
        result['goals'].update({
            'inference_ms': {'value': sp['inference_1_thread']['median_ms'], 'goal': '<= 2',
                             'met': sp['inference_1_thread']['median_ms'] <= 2},
            'inference_cpu_ms': {'value': sp['inference_1_thread']['cpu_median_ms'],
                                 'goal': '<= 2 (thread CPU)',
                                 'met': sp['inference_1_thread']['cpu_median_ms'] <= 2},
            'full_retrain_s': {'value': sp['full_retrain_1_thread']['seconds'],
                               'images': sp['full_retrain_1_thread']['images'],
                               'goal': '<= 30 (840 images)',
                               'met': sp['full_retrain_1_thread']['seconds'] <= 30},
            'full_retrain_cpu_s': {'value': sp['full_retrain_1_thread']['cpu_s'],
                                   'goal': '<= 30 (840 images)',
                                   'met': sp['full_retrain_1_thread']['cpu_s'] <= 30},
            'fast_adapt_s': {'value': sp['fast_adapt_1_thread']['seconds'], 'goal': '<= 2',
                             'met': sp['fast_adapt_1_thread']['seconds'] <= 2}})
        end = result['models']['cnn']['steps'][-1]['calibration']
        result['goals']['ece_at_end'] = {
            'value': end['calibrated']['ece'], 'raw': end['raw']['ece'], 'goal': 'lower than raw',
            'met': end['calibrated']['ece'] < end['raw']['ece']}
    print_table(result)
    write_json(result, args.out)
    plot(result, args.plot)
    print(f'wrote {args.plot}')
    if 'cnn' in result['models'] and TEST_METAS and not args.speed_only:
        n = plot_errors(result['models']['cnn'], t_images, TEST_METAS, args.errors)
        print(f'wrote {args.errors} ({n} wrong held-out images)')
    return 0


def print_table(result):
    """Print the adaptation table and the speed figures."""
    for arch, curve in result['models'].items():
        objs = [o for o in curve['steps'][0]['objects'] if o != '_all']
        print(f'\n{arch}: p(desired grasp) / correct-grasp rate on held-out views')
        print('added  ' + ' '.join(f'{o[:12]:>13s}' for o in objs))
        for s in curve['steps']:
            print(f'{s["new_examples"]:5d}  ' + ' '.join(
                f'{s["objects"][o]["p_desired"]:6.2f}/{s["objects"][o]["correct"]:<6.2f}'
                for o in objs))
        full = curve['full_retrain_at_end']['objects']
        print(' full  ' + ' '.join(f'{full[o]["p_desired"]:6.2f}/{full[o]["correct"]:<6.2f}'
                                   for o in objs))
    m = result['machine']
    print(f'\nspeed (machine: {m["processor"]}, {m["cpus"]} CPUs, load average '
          f'{m["load_average_1_5_15"][0]:.1f} at start)')
    for arch, sp in result['speed'].items():
        if arch == 'idle_process':
            print(f'  process with torch and the data loaded, idle: peak '
                  f'{sp["peak_rss_mb"]:.0f} MB')
            continue
        inf, tr, ad = (sp['inference_1_thread'], sp['full_retrain_1_thread'],
                       sp['fast_adapt_1_thread'])
        print(f'  {arch:9s} inference {inf["median_ms"]:.2f} ms/frame (p95 {inf["p95_ms"]:.2f}; '
              f'thread CPU {inf.get("cpu_median_ms", float("nan")):.2f}, p95 '
              f'{inf.get("cpu_p95_ms", float("nan")):.2f}; peak {inf["peak_rss_mb"]:.0f} MB) | '
              f'full retrain {tr["seconds"]:.1f} s (CPU {tr["cpu_s"]:.1f} s) on {tr["images"]} '
              f'images (peak '
              f'{tr["peak_rss_mb"]:.0f} MB) | adapt {ad["seconds"]:.2f} s warm, '
              f'{ad["cold_seconds"]:.2f} s cold (CPU '
              f'{ad["cpu_s"]:.2f} s, peak {ad["peak_rss_mb"]:.0f} MB)')
        prev, two = sp.get('full_retrain_1_thread_previous'), sp.get('full_retrain_2_threads')
        if prev and two:
            print(f'  {"":9s} full retrain, previous recipe in this run: {prev["seconds"]:.1f} s '
                  f'(CPU {prev["cpu_s"]:.1f} s); current on 2 threads: {two["seconds"]:.1f} s '
                  f'(CPU {two["cpu_s"]:.1f} s); trained on {tr.get("trained_on", "?")} '
                  f'(25 % held out for calibration and metrics), {tr["epochs"]} epochs')
        nf = sp.get('inference_1_thread_no_flip')
        if nf:
            print(f'  {"":9s} inference without the mirror view (batch of 1, not 2): '
                  f'{nf["median_ms"]:.2f} ms/frame (thread CPU {nf["cpu_median_ms"]:.2f}) '
                  f'against {inf["median_ms"]:.2f} (thread CPU {inf["cpu_median_ms"]:.2f})')
        steps_by = result['models'][arch].get('steps_by', 'adapt')
        kind = {'full': 'full-retrain', 'finetune': 'fine-tune'}.get(steps_by, 'adaptation')
        print(f'  {"":9s} {kind} steps in '
              f'the experiment: '
              + ', '.join(f'{t:.2f}' for t in result['models'][arch]['adapt_s']) + ' s')
    for arch, curve in result['models'].items():
        rows = [(f'+{s["new_examples"]}', s.get('calibration')) for s in curve['steps']]
        rows.append(('full', curve['full_retrain_at_end'].get('calibration')))
        print(f'\n{arch}: calibration on held-out views (ECE; share of correct predictions '
              f'below the 0.6 threshold), raw -> published')
        for name, c in rows:
            if not c:
                continue
            r, k = c['raw'], c['calibrated']
            print(f'  {name:>5s} T={c["temperature"]:.3f}  ECE {r["ece"]:.3f} -> {k["ece"]:.3f}  '
                  f'mean confidence {r["mean_confidence"]:.2f} -> {k["mean_confidence"]:.2f} '
                  f'(accuracy {k["accuracy"]:.3f})  correct rejected '
                  f'{r["correct_rejected"]:.3f} -> {k["correct_rejected"]:.3f}  accepted '
                  f'correct {r["accepted_correct"]:.3f} -> {k["accepted_correct"]:.3f}')
    for spec, gs in result.get('goals_by_model', {}).items():
        print(f'\n{spec}: accuracy goals (held-out views, '
              f'{gs["max_drop_other_objects_points"]["held_out_per_object"]} per object)')
        for name, g in gs.items():
            print(f'  {name}: {g["value"]:.3f} (goal {g["goal"]}) '
                  f'{"MET" if g["met"] else "NOT MET"}')
        drops = gs['max_drop_other_objects_points']['per_object_images']
        print('  largest drop in images: ' + ', '.join(f'{o} {n}' for o, n in drops.items()))
    print('\ndefault model (cnn), all goals:')
    for name, g in result.get('goals', {}).items():
        print(f'  goal {name}: {g["value"]:.3f} (goal {g["goal"]}) '
              f'{"MET" if g["met"] else "NOT MET"}')


if __name__ == '__main__':
    sys.exit(main())
