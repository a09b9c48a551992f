"""Generative-grammar instructions (``language="grammar"``): varied, truthful R2R and REVERIE phrasings.

Writing an instruction has two steps. Content planning reads facts off the geometry: a
:class:`~.route.Route` turns a path into legs (runs of edges between turns, each turn classed by its angle),
rooms entered, storeys climbed and the objects passed on each side; a :class:`~.referrer.Referrer` names rooms
and objects so that they are singled out within the house (by colour, material, size, a relation to another
object, or the room). Surface realisation then expands those facts through :data:`~.rules.RULES`, a weighted
grammar whose choices are drawn from the caller's generator, so the same seed writes the same text. Every claim
is planned before it is worded: the grammar only chooses how to say it, and an alternative that names a slot is
only eligible when the planner filled that slot.

Headings follow the Matterport3DSimulator: 0 faces +y, clockwise positive, so a positive heading change is a
right turn and the walker's right is ``(cos h, -sin h)``.

The modules, in the order they build on each other:

- :mod:`.rules`: the weighted grammar (:data:`~.rules.RULES`); :mod:`.expand`: expanding it, tidying the text.
- :mod:`.lexicon`: words for objects, rooms, storeys and counts; :mod:`.appearance`: colour, material, finish
  and size words read off an object's albedo and extents.
- :mod:`.referrer`: phrases that single out a room or an object in the house (:class:`~.referrer.Referrer`).
- :mod:`.route`: what a path meets: turns, legs, rooms, storeys, objects passed (:class:`~.route.Route`).
- :mod:`.mentions`: the names one instruction has given; :mod:`.clauses` and :mod:`.stop`: its clauses.
- :mod:`.r2r` and :mod:`.reverie`: the R2R styles and the REVERIE phrasings; :mod:`.writer`: the
  :class:`~.writer.Writer` that :mod:`m3d2.synth.sampling` calls.
"""
