"""Generative-grammar instructions (``language="grammar"``): varied, truthful R2R and REVERIE phrasings.

Writing an instruction has two steps. Content planning reads facts off the geometry: :class:`Route` turns a
path into legs (runs of edges between turns, each turn classed by its angle), rooms entered, storeys climbed
and the objects passed on each side; :class:`Referrer` names rooms and objects so that they are singled out
within the house (by colour, material, size, a relation to another object, or the room). Surface realisation
then expands those facts through :data:`RULES`, a weighted grammar whose choices are drawn from the caller's
generator, so the same seed writes the same text. Every claim is planned before it is worded: the grammar only
chooses how to say it, and an alternative that names a slot is only eligible when the planner filled that slot.

Headings follow the Matterport3DSimulator: 0 faces +y, clockwise positive, so a positive heading change is a
right turn and the walker's right is ``(cos h, -sin h)``.
"""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass

import networkx as nx
import numpy as np

from m3d2.annotations import class_by_mpcat40
from m3d2.synth.catalog import FABRICS, KINDS, METALS, ON_TOP, WHITES, WOODS
from m3d2.synth.instructions import NOT_LANDMARKS, VERBS, Describer, HouseTasks, _heading

# Alternatives are separated by "|"; a trailing "*N" weights one N times (default 1); "<symbol>" expands another
# rule and "{slot}" is filled by the planner; an empty alternative says nothing.
RULES: dict[str, str] = {
    # Movement.
    "walk": "walk *10 | go *6 | head *5 | proceed *2 | move *2 | make your way *3 | continue *2 | travel | step "
    "| keep walking | carry on | advance | stroll | stride | keep moving | keep going | press on | go ahead "
    "| move along | keep heading | wander | navigate | walk on | move on",
    "go_in": "go into *5 | walk into *5 | enter *6 | step into *2 | head into *2 | move into | proceed into "
    "| make your way into | continue into | wander into | pass into | slip into | go on into | venture into "
    "| duck into | go straight into | cut into | head on into | move on into | walk inside | step inside | get into "
    "| amble into | stroll into | wander on into",
    "exit": "exit *5 | leave *5 | walk out of *3 | go out of *2 | step out of | head out of | get out of "
    "| make your way out of | move out of | depart from | exit out of | get yourself out of | exit from "
    "| walk out from | head out from | step away from | walk away from",
    "door": "the door *4 | the doorway *4 | the open door | the doorframe | the opening | the opening in the wall "
    "| the open doorway",
    "across": "across *3 | through *3 | along | straight through | all the way across | over to the other side of "
    "| traverse | cross over | make your way across | to the opposite side of",
    "down": "down *3 | along *2 | through | the length of",
    "to_end": "<walk> to the end of {room} *3 | <walk> all the way down {room} *2 "
    "| <walk> to the far end of {room} *2 | <walk> to the other end of {room} | follow {room} to its end "
    "| <walk> as far as you can in {room}",
    "over": "<walk> over {obj} *3 | cross {obj} *2 | step across {obj} | <walk> across {obj} *2",
    "under": "<walk> under {obj} *3 | pass beneath {obj} *2 | <walk> underneath {obj} | go below {obj}",
    "forward": "forward *4 | ahead *3 | straight *2 | straight ahead *2 | onward | forwards | straight on | onwards "
    "| further | farther",
    "briefly": "a bit | a little | a short distance | a couple of steps | a few steps | a step or two "
    "| just a little further | a short way | a few paces | only a little way | a pace or two | just a bit",
    "and": "and *8 | , then *5 | , and then *3 | and then *3 | , *2 | ; then | , after which | and immediately "
    "| and from there | and after that",
    "next": ". *6 | . Then, *3 | . Next, *2 | . After that, *2 | , then *3 | ; *2 | . From there, *2 | . Now "
    "| . Once there, | , and then | . Afterwards, | . At that point, | . Following that, | . From here, | . Then "
    "| . Continuing on, | . Here, | . Afterward, | . Keep going. | . Keep moving. | . Carry on. | . Continue. Then "
    "| . Following this, | . With that done, | . Having done that, | . Once done, | . Subsequently, | . Thereafter, "
    "| . Shortly after, | . A moment later, | . Right after that,",
    "about": "about *4 | around *2 | roughly *2 | approximately | nearly | almost | some | maybe | close to "
    "| just about | more or less",
    "opener": "*24 | okay, | alright, | first, *2 | to begin, | to start, | first of all, | from where you are, "
    "| from your starting point, | starting out, | right away, | initially, | from here, | so, | now, "
    "| to get started, | first things first, | from the start, | from this spot, | at the start, | for this one, "
    "| to begin with, | okay so, | at first, | as a first step, | first off, | for starters, | to kick things off, "
    "| well, | ok, | first up, | to get going, | step one:",
    # Turns: the planner picks the class from the angle, the grammar only the words.
    "turn_left": "turn left *10 | make a left *3 | hang a left *2 | take a left *4 | go left | turn to your left *2 "
    "| make a left turn | take a left turn | swing left | head left | turn to the left | pivot left "
    "| rotate to your left | swivel to the left | turn leftward | make a turn to the left | turn towards the left "
    "| take the left | veer off to the left | go to your left | cut left | hook a left | take a turn to the left "
    "| make a leftward turn",
    "turn_right": "turn right *10 | make a right *3 | hang a right *2 | take a right *4 | go right "
    "| turn to your right *2 | make a right turn | take a right turn | swing right | head right | turn to the right "
    "| pivot right | rotate to your right | swivel to the right | turn rightward | make a turn to the right "
    "| turn towards the right | take the right | veer off to the right | go to your right | cut right | hook a right "
    "| take a turn to the right | make a rightward turn",
    "quarter_left": "turn ninety degrees to the left | make a ninety-degree left turn "
    "| make a quarter turn to the left | turn left at a right angle | turn 90 degrees left",
    "quarter_right": "turn ninety degrees to the right | make a ninety-degree right turn "
    "| make a quarter turn to the right | turn right at a right angle | turn 90 degrees right",
    "sharp_left": "make a sharp left | turn sharply to the left | take a hard left | turn hard left",
    "sharp_right": "make a sharp right | turn sharply to the right | take a hard right | turn hard right",
    "slight_left": "veer left *3 | bear left *3 | go slightly left | turn slightly left *2 | make a slight left "
    "| keep left | take a slight left | curve left | angle left | drift to the left | go a little to the left "
    "| turn a bit to the left | head off to the left | bear slightly left",
    "slight_right": "veer right *3 | bear right *3 | go slightly right | turn slightly right *2 | make a slight right "
    "| keep right | take a slight right | curve right | angle right | drift to the right | go a little to the right "
    "| turn a bit to the right | head off to the right | bear slightly right",
    "around": "turn around *10 | turn all the way around | turn back | make a u-turn | do a u-turn | spin around "
    "| do an about-face | face the opposite direction | turn to face the other way | reverse direction "
    "| turn 180 degrees | rotate 180 degrees | pivot around | turn yourself around | double back | turn on your heel "
    "| about turn | flip around | wheel around | turn to face behind you",
    "straight": "go straight *6 | continue forward *3 | walk straight ahead *3 | keep going straight *2 "
    "| head straight | go forward *2 | move forward | continue straight | carry on straight | walk forward *2 "
    "| keep straight | go straight ahead | proceed straight | go directly forward | keep heading forward "
    "| walk directly ahead | go straight on | keep walking straight | walk straight on | move straight ahead "
    "| go straight forward | advance straight ahead | head directly forward | keep on going straight "
    "| go straight through | walk on straight ahead | march straight ahead | head onward | keep heading straight "
    "| move directly ahead",
    "exact_slight_left": "turn about forty-five degrees to the left | turn roughly forty-five degrees left",
    "exact_slight_right": "turn about forty-five degrees to the right | turn roughly forty-five degrees right",
    "around_left": "turn around to your left | turn around counterclockwise | turn around anticlockwise "
    "| spin around to the left | turn back over your left shoulder",
    "around_right": "turn around to your right | turn around clockwise | spin around to the right "
    "| turn back over your right shoulder",
    "manner": " *12 | slowly | carefully | steadily | calmly | gently | briskly | quietly | cautiously | casually",
    "ing_left": "turning left *3 | making a left | taking a left | hanging a left | going left",
    "ing_right": "turning right *3 | making a right | taking a right | hanging a right | going right",
    "ing_around": "turning around *3 | making a u-turn | turning back",
    "ing_slight_left": "veering left | bearing left | turning slightly left",
    "ing_slight_right": "veering right | bearing right | turning slightly right",
    "after_ing": "after {ing}, *3 | once you finish {ing}, | right after {ing}, | immediately after {ing}, "
    "| having finished {ing},",
    "first_turn": "begin by {ing} *3 | start by {ing} *3 | first, try {ing} | kick off by {ing}",
    # Where a turn happens.
    "at_node": "at *4 | by *2 | next to | near | beside | once you reach *2 | when you get to *2 | as you reach "
    "| when you come to | upon reaching | level with | alongside",
    "end_of": "at the end of {room} *3 | when you reach the end of {room} *2 | where {room} ends "
    "| at the far end of {room}",
    "on_entering": "as you enter {room} *2 | once you are in {room} *2 | upon entering {room} "
    "| right after you enter {room} | as soon as you step into {room} | once inside {room} | when you reach {room} "
    "| once you get into {room} | after entering {room} | as you walk into {room} | when you step into {room}",
    "top_stairs": "at the top of the stairs *3 | once you are upstairs | when you reach the top | at the top",
    "bottom_stairs": "at the bottom of the stairs *3 | once you are downstairs | when you reach the bottom "
    "| at the foot of the stairs",
    # Landmarks along the way.
    "past": "past *6 | by *2 | beyond | alongside",
    "pass": "pass *5 | walk past *5 | go past *4 | move past | continue past | head past | walk by *2 | go by "
    "| stroll past | make your way past | squeeze past | slip past | brush past | go alongside | keep walking past "
    "| travel past | stride past | walk alongside | proceed past | move along past | skirt past | edge past "
    "| brush by | glide past | walk beside | go beside | pass alongside",
    "on_side": "on your {side} *8 | to your {side} *4 | on the {side} *2 | at your {side} | on the {side} side "
    "| to the {side} | on your {side} hand side | off to your {side}",
    "towards": "towards *5 | toward *4 | in the direction of | straight for | up to *2 | over to | on towards "
    "| on toward",
    "between": "between *5 | in between *2 | through the gap between | through the space between",
    "see": "you will see {obj} <on_side> *3 | you'll notice {obj} <on_side> *2 | {obj} will be <on_side> *2 "
    "| you should spot {obj} <on_side> | look out for {obj} <on_side> | there will be {a_obj} <on_side> "
    "| you'll be passing {obj} <on_side> | keep an eye out for {obj} <on_side> | you will walk by {obj} <on_side> "
    "| {obj} should be <on_side> | notice {obj} <on_side> as you go | you'll catch sight of {obj} <on_side> "
    "| {obj} comes into view <on_side> | {obj} will be visible <on_side> | you can't miss {obj} <on_side> "
    "| {obj} sits <on_side> | spot {obj} <on_side> as you go | {obj} will appear <on_side> "
    "| glance to your {side} and you'll see {obj}",
    "ignore": "ignore {obj} <on_side> *3 | don't go through {obj} <on_side> *2 | do not take {obj} <on_side> "
    "| skip {obj} <on_side> | walk past {obj} <on_side> without going through it | pass by {obj} <on_side>",
    "count_pass": "<pass> {count} {plural} <on_side> *3 | {count} {plural} will be <on_side> "
    "| go past {count} {plural} <on_side> | you will pass {count} {plural} <on_side> "
    "| you'll go by {count} {plural} <on_side> | <pass> {count} {plural} lined up <on_side> "
    "| there are {count} {plural} <on_side> as you go",
    "watch": "watch out for {obj} *2 | careful not to bump into {obj} *2 | mind {obj} | be careful around {obj} "
    "| avoid bumping into {obj} | steer clear of {obj} | squeeze by {obj} | step around {obj} | go around {obj} "
    "| walk around {obj} | make your way around {obj} | take care around {obj} | don't knock into {obj} | dodge {obj} "
    "| be mindful of {obj} | mind your step around {obj}",
    "keep_side": "stay to the {other} of {obj} *2 | pass to the {other} of {obj} *2 "
    "| go around the {other} side of {obj} | keep to the {other} of {obj} | walk on the {other} side of {obj} "
    "| make sure {obj} stays <on_side> | pass {obj}, keeping it <on_side>",
    "along": "<walk> along {obj} *3 | <walk> alongside {obj} *2 | follow {obj} | <walk> the length of {obj} "
    "| skirt along {obj}",
    "turn_door": "{turn} through the door *3 | {turn} through the doorway *2 | {turn} and go through the door "
    "| {turn} and take the doorway | {turn} into the open doorway",
    "avoid": "don't go into {room} *2 | do not enter {room} *2 | avoid {room} | stay out of {room} | skip {room} "
    "| don't turn into {room} | ignore the entrance to {room} | bypass {room} | don't step into {room} "
    "| there is no need to enter {room} | keep out of {room} | there's no need to go into {room}",
    "contents": "which has {contents} *3 | which contains {contents} *2 | with {contents} in it "
    "| where you will see {contents} | a room with {contents} | furnished with {contents} | the one with {contents} "
    "| containing {contents} | which holds {contents} | which is home to {contents}",
    "now_in": "you should now be in {room} *2 | you are now in {room} | you will now be in {room} | this is {room} "
    "| you have now reached {room} | you're now inside {room} | you should be standing in {room}",
    "summary": "<walk> {items} *4 | your route takes you {items} *2 | the path leads {items} "
    "| follow the route {items} | the way goes {items} | you will go {items} | make your way {items} *2 "
    "| your path goes {items} | the route runs {items} | you'll travel {items}",
    "until": "until you reach {x} *4 | until you get to {x} *3 | until you come to {x} *2 | till you reach {x} "
    "| until you arrive at {x} | until you're near {x} | as far as {x} | until you are right by {x} "
    "| up until you reach {x}",
    # Stairs and storeys.
    "up": "go up the stairs *4 | walk up the stairs *3 | climb the stairs *3 | head upstairs *3 | go upstairs *3 "
    "| take the stairs up *3 | take the staircase up to {floor} *3 | climb up to {floor} *2 | go up to {floor} *2 "
    "| walk up the steps | ascend the stairs | head up the staircase | make your way up the stairs "
    "| climb the staircase to {floor}",
    "down_stairs": "go down the stairs *4 | walk down the stairs *3 | head downstairs *3 | go downstairs *3 "
    "| take the stairs down *3 | take the staircase down to {floor} *3 | go down to {floor} *2 | walk down the steps "
    "| descend the stairs | head down the staircase | make your way down the stairs | descend to {floor}",
    # Where to stop.
    "stop": "stop *10 | wait *5 | halt *2 | pause | come to a stop | stop walking | come to a halt | stop moving "
    "| stop and wait | stop there | stop right away | come to a standstill | stop in your tracks",
    "stay": "<stop> *12 | stand *2 | stay | remain | stand still | wait patiently | stay put | come to rest "
    "| wait quietly | stand and wait | position yourself | hold your position | linger | settle | stand there "
    "| stay right there | pull up | park yourself | plant yourself",
    "stop_at": "<stay> <beside_rel> {beside} *6 | <stay> in front of {ahead} *3 | <stay> facing {ahead} *2 "
    "| <stop> just before {ahead} | <stay> directly in front of {ahead} | <stay> with {side_obj} <on_side> *3 "
    "| <stop> once {side_obj} is <on_side> | <stop> when you have passed {behind} | <stop> just past {behind} *2 "
    "| <stop> right after {behind} | <stay> at {count_obj} *5 | <stay> near {near} *2 | <stay> close to {near} "
    "| <stay> in {room} *2 | <stay> inside {room} | <stop> as soon as you enter {entered} *2 "
    "| <stop> just inside {entered} *2 | <stay> in the doorway of {doorway} *2 | <stay> at the entrance to {doorway} "
    "| <stay> in the middle of {middle} *2 | <stay> in the center of {middle} | <stay> in the centre of {middle}",
    "beside_rel": "next to *6 | by *3 | beside *3 | near | close to | right next to *2 | alongside | right by "
    "| within reach of | adjacent to | immediately beside | just next to | right beside",
    "done": "you are done when you reach {target} | you have arrived once you reach {target} | your goal is {target} "
    "| {target} is where you should stop | you will end up at {target} | your destination is {target} "
    "| finish at {target} | end at {target} | {target} is the end of the route | you are finished at {target} "
    "| {target} marks the end | the walk ends at {target} | your final destination is {target} "
    "| the route ends at {target} | the spot you want is at {target} | that is it once you reach {target} "
    "| you've made it once you reach {target} | that is all: {target} is the goal | arrival is at {target} "
    "| you should now be at your destination, {target} | you will have arrived once you are at {target} "
    "| {target} is the finish | consider yourself done at {target} | {target} is where your journey ends "
    "| the trip ends at {target}",
    "final": ", and <stop_at>. *5 | ; <stop_at>. *2 | , then <stop_at>. *2 | <final_sentence> *8",
    "final_sentence": ". <stop_at>. *10 | . <stop_at> <there>. *2 | . <done>. *3 | . Finally, <stop_at>. *2 "
    "| . <stop_at> and wait there. | . <stop_at>, and you are done. *2 | . <stop_at> and you're there. "
    "| . <stop_at>; that is the goal. | . <stop_at> and remain there. | . Lastly, <stop_at>. "
    "| . <stop_at>. That's it. | . <stop_at>. You have arrived. | . Eventually, <stop_at>. "
    "| . <stop_at>; you've reached your destination. | . <stop_at>. This is the spot. | . <stop_at> and stay there. "
    "| . <stop_at>; you have reached the goal. | . <stop_at>. That is all. | . <stop_at>. You've made it. "
    "| . <stop_at>. That is your destination. | . <stop_at>. This is where the route ends. "
    "| . <stop_at> and wait for further instructions. | . <stop_at>, then await further instructions. "
    "| . <stop_at>. That's the end of the route. | . <stop_at>. That is your final position. "
    "| . <stop_at>. Well done. | . <stop_at>. This is the endpoint. | . <stop_at>. Mission accomplished. "
    "| . <stop_at>. You're all set. | . <stop_at>. Job done. | . <stop_at>. That should be it.",
    "there": "there | right there | at that spot | in that spot | in place | ",
    # Goal-only.
    "go_to": "go to *6 | walk to *5 | head to *3 | make your way to *3 | proceed to *2 | find *2 | go into *2 "
    "| navigate to | get yourself to | travel to | move to | head over to | go over to | walk over to "
    "| find your way to | locate | go on to | head toward",
    "goal_open": "<go_to> {goal} *10 | get to {goal} | find and enter {goal} | reach {goal} | aim for {goal} "
    "| get over to {goal} | go find {goal} | walk on to {goal} | head straight to {goal} | go all the way to {goal} "
    "| make it to {goal} | track down {goal} | seek out {goal} | venture to {goal}",
    "goal_state": "your goal is {goal} | you need to get to {goal} | the destination is {goal} "
    "| you want to reach {goal} | you're going to {goal} | the target is {goal} | you are heading for {goal} "
    "| the goal is in {goal} | your final destination is {goal} | the place you want is {goal} "
    "| you are looking for {goal} | you should end up in {goal} | the room you want is {goal} | {goal} is your target "
    "| you are bound for {goal}",
    "via": "by way of {via} | via {via} *2 | passing through {via} *2 | going through {via} | through {via} "
    "| crossing {via}",
    "trip": "it's a short walk *2 | it is not far | it's only a few steps | this one is quick | it's close by",
    "long_trip": "it's a bit of a walk *2 | it is quite far | this is a longer walk | it takes a while",
    # Start orientations.
    "facing": "facing {facing} *3 | with {facing} in front of you *2 | starting with {facing} ahead of you "
    "| looking at {facing} | as you face {facing} | while facing {facing} | with {facing} straight ahead "
    "| looking toward {facing} | gazing at {facing} | eyes on {facing}",
    "with_behind": "with {behind_start} behind you *3 | with your back to {behind_start} *3 "
    "| keeping {behind_start} at your back | facing away from {behind_start} | with {behind_start} at your back "
    "| with {behind_start} directly behind you",
    "with_side": "with {side_start} <on_side> | starting with {side_start} <on_side>",
    "start_from": "from {start} | starting in {start} *2 | beginning in {start} | starting from {start} "
    "| once you leave {start}",
    "you_are_in": "you are in {start} | you start in {start} | you begin in {start} | you are standing in {start} "
    "| right now you are in {start}",
    "start_room": "you are in {start}, <contents_of> *2 | you start in {start}, <contents_of> "
    "| you're standing in {start}, <contents_of> | you begin in {start}, <contents_of>",
    "contents_of": "which has {contents} *3 | with {contents} | a room with {contents} | where you can see {contents}",
    # Object relations used to single an object out.
    "closest": "closest to *4 | nearest to *2 | nearest *2 | next to *2 | by | beside | right by",
    "furthest": "furthest from *4 | farthest from *3 | furthest away from *2 | farthest away from",
    "lies_between": "between *4 | in between *2 | placed between | standing between | sitting between",
    "rel_clause": " *10 | that is | which is | located | positioned | that sits | that stands",
    "on_top": "on *5 | on top of *2 | sitting on | resting on | placed on | standing on",
    "on_wall": "on the wall *3 | hanging on the wall *2 | mounted on the wall | up on the wall",
    "larger": "larger *3 | bigger *3",
    "smaller": "smaller *3 | littler",
    "taller": "taller *3 | higher",
    "lower": "lower *3 | shorter *2",
    "largest": "largest *3 | biggest *3",
    "smallest": "smallest *3 | tiniest",
    "tallest": "tallest *3 | highest",
    "lowest": "lowest *3 | shortest *2",
    "master": "master bedroom *3 | main bedroom *2 | largest bedroom *2 | big bedroom | primary bedroom",
    # REVERIE.
    "could_you": "please <verb> *4 | <verb> *6 | could you <verb> *2 | can you <verb> *2 | would you <verb> "
    "| i need you to <verb> | i want you to <verb> | go and <verb> | kindly <verb> | i'd like you to <verb> "
    "| it's time to <verb> | you need to <verb> | your task is to <verb> | help me <verb> | be a dear and <verb> "
    "| quickly <verb> | remember to <verb> | don't forget to <verb> | please go and <verb> | you should <verb> "
    "| we need you to <verb> | your job is to <verb> | make sure to <verb> | see if you can <verb> | try to <verb> "
    "| go ahead and <verb> | i would like you to <verb> | hurry and <verb> | take a moment to <verb> "
    "| you must <verb> | i'd appreciate it if you would <verb> | someone needs to <verb> | do me a favor and <verb> "
    "| make your way over and <verb> | it would be great if you could <verb> | we would like you to <verb> "
    "| please make sure to <verb> | i'd be grateful if you could <verb> | please be sure to <verb> "
    "| could you quickly <verb> | i'd love it if you could <verb> | would you kindly <verb>",
    "verb": "{verb}",
    "thanks": " *12 | , please | , thanks | , thank you | when you get a chance | for me | right away | now "
    "| if you can | as soon as possible | before dinner | this afternoon | today | soon | when you can | at once "
    "| before the guests arrive | while you are there | thanks a lot | much appreciated | cheers",
    "short": "<could_you> {target} in {room} <thanks> *5 | <go_to> {room} and <verb> {target} *4 "
    "| in {room}, <verb> {target} <thanks> *3 | <could_you> {target} located in {room} *2 "
    "| <could_you> {target} that is in {room} *2 | there is {a_target} in {room}; {verb_it} *2 "
    "| find {target} in {room} and {verb_it} <thanks> *2 | <go_to> {room} {level} and <verb> {target} *3 "
    "| {target} in {room} needs attention; {verb_it} | inside {room}, <verb> {target} "
    "| <verb> {target}, the one in {room} *2 | head into {room} and <verb> {target} *2 "
    "| enter {room} and <verb> {target} *2 | in {room} {level}, <verb> {target} *2 "
    "| go up to {room} {level} and <verb> {target} | look for {target} in {room} and {verb_it} "
    "| once in {room}, <verb> {target} | <go_to> {room} to <verb> {target} | walk over to {room} and <verb> {target} "
    "| there's {a_target} in {room} that you need to <verb> | you'll find {target} in {room}; {verb_it} "
    "| the task is in {room}: <verb> {target} | {target} is in {room}; please {verb_it} "
    "| search {room} for {target} and {verb_it} | task: <verb> {target} in {room} "
    "| your mission is to <verb> {target} in {room} | over in {room}, <verb> {target} "
    "| there should be {a_target} in {room}; {verb_it} | inside {room} there is {a_target}; {verb_it} "
    "| locate {target} in {room} and {verb_it} | pop into {room} and <verb> {target} "
    "| when you get to {room}, <verb> {target}",
    "long_open": "starting in {start}, *3 | from {start}, *3 | leave {start}, *2 | walk out of {start}, "
    "| begin in {start} and | you are in {start}; | exit {start} and | head out of {start}, "
    "| you start in {start}, so | beginning from {start}, | get out of {start}, | leaving {start}, | out of {start}, "
    "| from where you are, *3 | from your current spot, | starting from here, | from here, "
    "| setting off from {start}, | after leaving {start},",
    "long": "<long_open> <long_route> and <verb> {target} in {room}. *4 "
    "| <long_open> <long_route>; in {room}, <verb> {target}. *3 "
    "| <long_open> <long_route>, then find {target} in {room} and {verb_it}. *2 "
    "| <long_open> <long_route> to reach {room}. <could_you> {target}. *2 "
    "| <long_open> <long_route> into {room} {level}, and <verb> {target} there. *2 "
    "| <long_open> <long_route> until you are in {room}, where you should <verb> {target}. *2 "
    "| <long_open> <long_route>. When you reach {room}, <verb> {target}. *2 "
    "| <long_open> <long_route>; {target} is in {room}, so {verb_it}. "
    "| <long_open> <long_route> and, once in {room}, <verb> {target}. "
    "| <long_open> <long_route>. In {room} you will find {target}; {verb_it}. "
    "| <long_open> <long_route> and look for {target} in {room}; {verb_it}.",
    "long_route": "<walk> past {landmark} *4 | go by {landmark} *2 | pass {landmark} *3 | <walk> towards {landmark} "
    "| <walk> through {via} *3 | go through {via} *2 | cross {via} *2 | head through {via} "
    "| <walk> past {landmark} and through {via} *3 | {stairs} *6 | {stairs} and <walk> past {landmark} *3 "
    "| <walk> <forward> | <walk> a short way | go a little further | <walk> along the way past {landmark} "
    "| keep going past {landmark} | go on past {landmark}",
}

_SYMBOL = re.compile(r"<(\w+)>")
_SLOT = re.compile(r"\{(\w+)\}")
_WEIGHT = re.compile(r"^(.*?)\s*\*(\d+)$")


@functools.cache
def _alternatives(symbol: str) -> tuple[tuple[str, int], ...]:
    """(text, weight) of each alternative of a rule."""
    out = []
    for alt in RULES[symbol].split("|"):
        m = _WEIGHT.match(alt.strip())
        out.append((m.group(1), int(m.group(2))) if m else (alt.strip(), 1))
    return tuple(out)


@functools.cache
def _eligible(text: str, given: frozenset[str]) -> bool:
    """Whether every slot that ``text`` names is given and every symbol in it has an eligible alternative."""
    if not set(_SLOT.findall(text)) <= given:
        return False
    return all(any(_eligible(a, given) for a, _ in _alternatives(s)) for s in _SYMBOL.findall(text))


class Grammar:
    """Weighted random expansion of :data:`RULES`. A slot value is a string, or a list of strings (one is
    drawn at every use); a slot that is missing, None or empty makes the alternatives naming it ineligible."""

    def __init__(self, rng: np.random.Generator):
        self.rng = rng

    def pick(self, options: list):
        return options[int(self.rng.integers(len(options)))]

    def chance(self, p: float) -> bool:
        return bool(self.rng.random() < p)

    def __call__(self, text: str, **slots) -> str:
        slots = {k: v for k, v in slots.items() if v}
        given = frozenset(slots)

        def symbol(m: re.Match) -> str:
            alts = [(a, w) for a, w in _alternatives(m.group(1)) if _eligible(a, given)]
            if not alts:
                raise ValueError(f"no alternative of <{m.group(1)}> fits the slots {sorted(given)}")
            w = np.array([w for _, w in alts], dtype=np.float64)
            return self(alts[int(self.rng.choice(len(alts), p=w / w.sum()))][0], **slots)

        def slot(m: re.Match) -> str:
            value = slots[m.group(1)]
            return value if isinstance(value, str) else self.pick(value)

        return _SLOT.sub(slot, _SYMBOL.sub(symbol, text))


def tidy(text: str) -> str:
    """One instruction from an expansion: single spaces, no space before punctuation, no doubled punctuation,
    capitals after sentence ends, a final full stop."""
    text = re.sub(r"\s+", " ", text).strip(" ,;")
    text = re.sub(r"\s+([,.;:!?])", r"\1", text)
    text = re.sub(r"[,;:]+\s*([,.;!?])", r"\1", text)
    text = re.sub(r"([.!?])[.,;]+", r"\1", text)
    text = re.sub(r"(^|[.!?]\s+)([a-z])", lambda m: m.group(1) + m.group(2).upper(), text)
    text = re.sub(r"\bi(?=\b|')", "I", text)
    text = text if text.endswith((".", "!", "?")) else text + "."
    return re.sub(r"((?:^|(?<=[.!?] ))(?:Could|Can|Would) you[^.!?]*)\.", r"\1?", text)


# Words for things. Every surface form of a kind is its own, except the head noun ("chair" also names office
# chairs), which :meth:`Referrer.matches` accounts for.
OBJECT_WORDS = {
    "chair": ["chair"],
    "office chair": ["office chair", "desk chair", "swivel chair"],
    "dining table": ["dining table"],
    "coffee table": ["coffee table"],
    "desk": ["desk", "writing desk", "work desk"],
    "sofa": ["sofa", "couch", "settee"],
    "bed": ["bed"],
    "cabinet": ["cabinet", "storage cabinet"],
    "kitchen cabinet": ["kitchen cabinet", "cupboard", "kitchen cupboard"],
    "dresser": ["dresser", "chest of drawers", "bureau"],
    "pillow": ["pillow", "cushion", "throw pillow"],
    "picture": ["picture", "painting", "framed picture", "artwork", "framed print", "wall art"],
    "door": ["door"],
    "plant": ["plant", "houseplant", "indoor plant"],
    "potted plant": ["potted plant", "flower pot", "plant pot"],
    "sink": ["sink", "basin", "washbasin", "wash basin"],
    "kitchen sink": ["kitchen sink"],
    "toilet": ["toilet", "toilet bowl", "commode"],
    "tv": ["TV", "television", "TV set", "flat screen", "flat-screen TV"],
    "computer monitor": ["computer monitor", "computer screen", "display"],
    "floor lamp": ["floor lamp", "standing lamp", "floor light"],
    "table lamp": ["table lamp"],
    "bookshelf": ["bookshelf", "bookcase", "shelving unit", "book shelf", "set of shelves"],
    "refrigerator": ["refrigerator", "fridge"],
    "stove": ["stove", "oven", "cooker", "range", "stovetop"],
    "kitchen counter": ["kitchen counter", "countertop", "worktop"],
    "curtain": ["curtain", "drape", "curtain panel"],
    "stool": ["stool"],
    "mirror": ["mirror", "wall mirror", "looking glass"],
    "washing machine": ["washing machine", "washer", "laundry machine"],
    "stairs": ["staircase", "stairs", "stairway"],
    "staircase": ["staircase", "stairs", "stairway"],
    "railing": ["railing", "banister", "handrail"],
    "box": ["box", "storage box", "crate"],
    "rug": ["rug", "carpet", "area rug", "mat"],
    "ceiling lamp": [
        "ceiling lamp",
        "ceiling light",
        "pendant light",
        "hanging lamp",
        "light fixture",
        "overhead light",
    ],
}
HANGING = {"picture", "mirror"}
RELATIONS = ("<closest>", "<furthest>", "<lies_between>", "<on_top>")  # what 'there is a ...' cannot say
LONG = {"sofa", "kitchen counter", "bed", "bookshelf", "dining table", "desk", "kitchen cabinet"}  # walked along
OVERHEAD = {"rug": "<over>", "ceiling lamp": "<under>"}  # walked over or under, when right on the path
PLURAL_FREE = {"stairs"}
ROOM_WORDS = {
    "living room": ["living room", "lounge", "sitting room"],
    "bedroom": ["bedroom"],
    "kitchen": ["kitchen", "kitchen area", "cooking area"],
    "bathroom": ["bathroom", "restroom", "washroom", "powder room", "lavatory"],
    "dining room": ["dining room", "dining area", "eating area"],
    "office": ["office", "study", "home office", "workroom"],
    "hallway": ["hallway", "hall", "corridor", "passageway", "passage", "walkway"],
    "laundry room": ["laundry room", "laundry", "utility room"],
    "entryway": ["entryway", "entrance hall", "foyer"],
    "family room": ["family room", "den"],
    "game room": ["game room", "games room", "playroom"],
    "closet": ["closet", "walk-in closet"],
    "porch": ["porch"],
    "garage": ["garage"],
    "stairs": ["stair hall", "stairwell", "landing"],  # not 'staircase': walking 'down' it would read as descending
}
HALL_LIKE = {"hallway", "entryway", "porch"}
FLOORS = {
    0: ["the ground floor", "the main floor", "the lower level"],
    1: ["the second floor", "the upper floor", "the upper level"],
    2: ["the third floor", "the third level"],
}
ORDINALS = ["first", "second", "third", "fourth", "fifth"]
NUMBERS = "zero one two three four five six seven eight nine ten eleven twelve thirteen fourteen fifteen".split()
COLOURS = {
    "white": (0.92, 0.92, 0.9),
    "cream": (0.9, 0.85, 0.7),
    "beige": (0.8, 0.7, 0.53),
    "light grey": (0.76, 0.78, 0.8),
    "grey": (0.56, 0.56, 0.58),
    "dark grey": (0.3, 0.3, 0.33),
    "black": (0.08, 0.08, 0.1),
    "red": (0.65, 0.15, 0.15),
    "dark red": (0.38, 0.07, 0.07),
    "pink": (0.9, 0.6, 0.65),
    "orange": (0.85, 0.45, 0.15),
    "terracotta": (0.7, 0.35, 0.2),
    "yellow": (0.85, 0.72, 0.28),
    "green": (0.25, 0.52, 0.28),
    "light green": (0.55, 0.78, 0.45),
    "dark green": (0.1, 0.3, 0.14),
    "blue": (0.2, 0.32, 0.62),
    "navy": (0.08, 0.1, 0.32),
    "light blue": (0.56, 0.75, 0.94),
    "purple": (0.45, 0.25, 0.55),
    "brown": (0.55, 0.36, 0.2),
    "light brown": (0.7, 0.52, 0.32),
    "dark brown": (0.33, 0.21, 0.1),
}
COLOUR_WORDS = {
    "grey": ["grey", "gray", "slate grey", "ash grey", "stone grey"],
    "light grey": ["light grey", "light gray", "pale grey", "silver"],
    "dark grey": ["dark grey", "dark gray", "charcoal", "graphite"],
    "white": ["white", "off-white", "snow-white", "bright white", "chalk white"],
    "cream": ["cream", "cream-colored", "ivory", "eggshell"],
    "beige": ["beige", "sand-colored", "khaki", "oatmeal", "buff"],
    "dark red": ["dark red", "maroon", "burgundy", "wine-colored"],
    "navy": ["navy", "navy blue", "dark blue"],
    "light brown": ["light brown", "tan", "honey-colored", "caramel", "camel"],
    "dark brown": ["dark brown", "chocolate brown", "coffee-colored"],
    "brown": ["brown", "chestnut"],
    "yellow": ["yellow", "mustard", "golden", "ochre"],
    "green": ["green", "leafy green", "forest green", "emerald", "olive green"],
    "red": ["red", "crimson", "brick red", "scarlet"],
    "blue": ["blue", "royal blue", "denim blue", "cobalt", "sapphire"],
    "light blue": ["light blue", "sky blue", "pale blue"],
    "orange": ["orange", "rust-colored"],
    "terracotta": ["terracotta", "clay-colored"],
    "black": ["black", "jet black", "ebony", "pitch black"],
}
NO_COLOUR = {"window", "mirror", "stairs", "staircase", "railing"}  # their colour is of glass or frame, not the thing
FRAMED = {"picture"}  # their colour is their frame's
ABSOLUTE_SIZES = {  # kind: (axis, from, to, word); axis 0 is the width, 2 the height
    "bed": [(0, 1.3, 1.5, "double"), (0, 1.5, 1.7, "queen-size"), (0, 1.7, 9, "king-size")],
    "cabinet": [(2, 1.5, 9, "tall"), (2, 0, 1.1, "low")],
    "kitchen cabinet": [(2, 1.5, 9, "tall"), (2, 0, 1.1, "low")],
    "bookshelf": [(2, 1.7, 9, "tall"), (2, 0, 1.45, "short")],
    "dining table": [(0, 1.6, 9, "long")],
    "sofa": [(0, 2.2, 9, "long"), (0, 0, 1.95, "two-seater")],
    "plant": [(2, 1.45, 9, "tall")],
    "picture": [(0, 0.85, 9, "large"), (0, 0, 0.55, "small")],
    "window": [(0, 1.3, 9, "wide"), (0, 0, 1.0, "narrow")],
    "tv": [(0, 1.15, 9, "big"), (0, 0, 0.9, "small")],
    "curtain": [(2, 2.15, 9, "long")],
}
MATERIALS = {"wood": WOODS, "metal": METALS, "fabric": FABRICS, "white": WHITES}
MATERIAL_WORDS = {
    "wood": ["wooden", "wood"],
    "metal": ["metal", "metallic", "steel"],
    "fabric": ["fabric", "cloth"],
    "ceramic": ["ceramic", "porcelain"],
}
FINISHES = {  # what each palette entry of the catalog looks like, by material and entry
    ("wood", 0): ["oak", "medium-toned wood"],
    ("wood", 1): ["pine", "maple", "light wood"],
    ("wood", 2): ["walnut", "dark wood", "mahogany", "espresso"],
    ("wood", 3): ["birch", "pale wood", "blond wood"],
    ("metal", 0): ["dark metal", "gunmetal", "black metal"],
    ("metal", 1): ["chrome", "stainless steel", "brushed metal"],
}
UPHOLSTERED = {"chair", "office chair", "sofa", "stool", "bed"}
MADE_OF = {  # the materials a kind's largest part is built from in the catalog (white ones: ceramic)
    **dict.fromkeys(["chair", "bed"], {"wood", "fabric"}),
    "office chair": {"metal", "fabric"},
    **dict.fromkeys(
        [
            "dining table",
            "coffee table",
            "desk",
            "cabinet",
            "kitchen cabinet",
            "dresser",
            "door",
            "bookshelf",
            "kitchen counter",
            "stool",
            "box",
        ],
        {"wood"},
    ),
    **dict.fromkeys(["sofa", "pillow", "curtain", "rug"], {"fabric"}),
    "picture": {"wood", "metal"},
    **dict.fromkeys(["refrigerator", "stove", "kitchen sink", "washing machine"], {"metal"}),
    **dict.fromkeys(["toilet", "sink"], {"white"}),
}
MATERIAL_NEAR, MATERIAL_MARGIN = 0.15, 0.06  # palette jitter is at most 0.08 a channel (0.14 in RGB distance)
EXTRA_VERBS = {
    "chair": [
        "push in",
        "pull out",
        "dust off",
        "carry over",
        "sit on",
        "straighten up",
        "vacuum under",
        "reposition",
        "tuck in",
        "polish",
        "fetch",
    ],
    "door": [
        "shut",
        "lock",
        "unlock",
        "hold open",
        "knock on",
        "wipe down",
        "paint",
        "prop open",
    ],
    "table": ["clear", "set", "polish", "tidy up", "dust", "clear off", "sanitize", "wipe off", "lay the cloth on"],
    "picture": ["take down", "adjust", "look at", "photograph", "level", "rehang", "tilt", "examine", "admire"],
    "cabinet": ["close", "empty", "organize", "look inside", "wipe down", "lock", "restock", "sort through", "shut"],
    "cushion": ["straighten", "pick up", "bring me", "wash", "plump up", "fetch", "put away", "rearrange", "shake out"],
    "window": ["close", "shut", "wash", "unlatch", "wipe", "polish", "check", "lock", "draw the blinds on"],
    "sofa": ["tidy up", "brush off", "sit on", "straighten", "fluff the cushions on", "sanitize", "dust off"],
    "bed": ["change the sheets on", "straighten", "strip", "smooth out", "put fresh linen on", "fluff the pillows on"],
    "chest_of_drawers": ["empty", "polish", "look in", "organize", "close", "wipe down", "sort through"],
    "plant": ["prune", "trim", "move", "mist", "check on", "repot", "feed", "fertilize", "turn"],
    "sink": ["rinse", "wipe", "unclog", "dry", "disinfect", "polish", "drain", "empty"],
    "toilet": ["scrub", "disinfect", "wipe down", "check", "sanitize", "unclog", "bleach"],
    "tv_monitor": ["switch off", "switch on", "wipe", "unplug", "mute", "adjust", "reset"],
    "lighting": ["switch on", "switch off", "check", "replace the bulb in", "dim", "unplug", "fix"],
    "shelving": ["organize", "wipe down", "arrange the books on", "clean", "sort", "straighten the books on"],
    "appliances": ["switch off", "wipe down", "empty", "inspect", "unplug", "check on", "turn on", "defrost", "open"],
}
GENERIC_VERBS = ["find", "check", "look at", "inspect"]
PARTICLES = {"off", "down", "up", "out", "over", "open", "in", "on", "away", "back"}
INSEPARABLE = {"look", "sit", "knock", "check"}


def verb_it(verb: str) -> str:
    """The verb phrase with 'it' as its object: 'dust it off', 'bring it to me', 'look at it'."""
    if verb.endswith(" me"):
        return f"{verb[:-3]} it to me"
    head, _, particle = verb.rpartition(" ")
    if particle in PARTICLES and head and head not in INSEPARABLE and " " not in head:
        return f"{head} it {particle}"
    return f"{verb} it"


def _words_for(name: str, table: dict[str, list[str]]) -> list[str]:
    return table.get(name, [name])


def head_noun(name: str) -> str:
    return name.split()[-1]


def plural(word: str) -> str:
    if word in PLURAL_FREE:
        return word
    if word.endswith("shelf"):
        return word[:-1] + "ves"
    return word + ("es" if word.endswith(("sh", "ch", "x", "ss")) else "s")


def indefinite(phrase: str) -> str:
    """'the red chair' -> 'a red chair' (an before a vowel letter)."""
    rest = phrase[4:] if phrase.startswith("the ") else phrase
    return ("an " if rest[:1].lower() in "aeiou" else "a ") + rest


def colour_name(rgb) -> str:
    """The nearest of :data:`COLOURS` to an RGB albedo in [0, 1]."""
    names = list(COLOURS)
    d = np.linalg.norm(np.array([COLOURS[n] for n in names]) - np.asarray(rgb)[None], axis=1)
    return names[int(np.argmin(d))]


def material_name(rgb, name: str) -> str | None:
    """'wood', 'metal', 'fabric' or 'ceramic' where the albedo is near one palette of the catalog and clearly
    nearer to it than to any other; None where the colour does not tell."""
    d = {m: float(np.min(np.linalg.norm(np.array(p) - np.asarray(rgb)[None], axis=1))) for m, p in MATERIALS.items()}
    best = min(d, key=d.get)
    if d[best] > MATERIAL_NEAR or any(d[m] < d[best] + MATERIAL_MARGIN for m in d if m != best):
        return None
    if best not in MADE_OF.get(name, ()):
        return None
    return "ceramic" if best == "white" else best


def size_word(name: str, size) -> str | None:
    """An adjective that an object's own extents (dx wide, dy deep, dz high, metres) make true, e.g. a 'king-size'
    bed, a 'tall' bookshelf; None for the middling ones."""
    for axis, lo, hi, word in ABSOLUTE_SIZES.get(name, []):
        if lo <= size[axis] < hi:
            return word
    return None


def finish_of(rgb, material: str) -> tuple[str, int] | None:
    """(material, index of the nearest entry of its catalog palette), e.g. ('wood', 2) for dark wood."""
    palette = MATERIALS.get(material)
    if palette is None:
        return None
    return material, int(np.argmin(np.linalg.norm(np.array(palette) - np.asarray(rgb)[None], axis=1)))


def _wrap(angle: float) -> float:
    return float((angle + np.pi) % (2 * np.pi) - np.pi)


def turn_class(delta: float) -> tuple[str, str | None]:
    """(kind, side) of a heading change in radians: kind is straight (under 30 degrees), slight (30 to 60),
    turn (60 to 135) or around; side is left or right (clockwise positive is right)."""
    d = np.degrees(_wrap(delta))
    if abs(d) > 135:
        return "around", None
    if abs(d) < 30:
        return "straight", None
    return ("slight" if abs(d) < 60 else "turn"), ("right" if d > 0 else "left")


def _per_instance(method):
    """Cache a method's results (positional arguments only) on its instance: a Referrer serves one house."""

    @functools.wraps(method)
    def cached(self, *args):
        memo = self.__dict__.setdefault("_memo", {})
        key = (method.__name__, *args)
        if key not in memo:
            memo[key] = method(self, *args)
        return memo[key]

    return cached


LANDMARK_SKIP = NOT_LANDMARKS - {"box"}  # boxes are landmarks too, as people name them


class Referrer(Describer):
    """Noun phrases for rooms and objects that single them out within the house, as lists of candidates (all
    true and distinguishing) for the grammar to choose from."""

    def __init__(self, house: HouseTasks, rng: np.random.Generator):
        super().__init__(house, rng)
        h = house
        self.xy = np.asarray(h.object_centers, dtype=np.float64)[:, :2]
        self.surfaces = [self._surfaces(k) for k in range(len(h.object_names))]
        sizes = h.object_sizes
        self.size_word = [None if sizes is None else size_word(n, sizes[k]) for k, n in enumerate(h.object_names)]
        colours = h.object_colors if h.object_colors is not None else [None] * len(h.object_names)
        self.rgb = [None if c is None else np.asarray(c, dtype=np.float64) for c in colours]
        self.colour = [
            None if c is None or n in NO_COLOUR else colour_name(c) for c, n in zip(self.rgb, h.object_names)
        ]
        self.material = [None if c is None else material_name(c, n) for c, n in zip(self.rgb, h.object_names)]
        self.finish = [None if m is None else finish_of(c, m) for c, m in zip(self.rgb, self.material)]
        self.levels = h.room_levels or [0] * len(h.room_types)
        self.adjacent = {r: set() for r in range(len(h.room_types))}
        for a, b in h.graph.edges:
            ra, rb = h.vp_room[a], h.vp_room[b]
            if ra != rb:
                self.adjacent[ra].add(rb)
                self.adjacent[rb].add(ra)
        floors = {h.object_rooms[k]: k for k, n in enumerate(h.object_names) if n == "floor"}
        self.floors = floors  # room -> its floor object (the room's extent and floor colour)
        self.area = {r: float(sizes[k][0] * sizes[k][1]) for r, k in floors.items()} if sizes is not None else {}

    def landmark_objects(self, room: int) -> list[int]:
        h = self.h
        return [
            k for k, (n, r) in enumerate(zip(h.object_names, h.object_rooms)) if r == room and n not in LANDMARK_SKIP
        ]

    def _surfaces(self, k: int) -> list[str]:
        """The words that name object k: its kind's, its head noun, and what its room or neighbours make it (a tall
        cabinet in a bedroom is a wardrobe, a cabinet under a TV a TV stand, a chair at a dining table a dining
        chair)."""
        h = self.h
        name, room = h.object_names[k], h.room_types[h.object_rooms[k]]
        out = [*_words_for(name, OBJECT_WORDS), *([head_noun(name)] if " " in name else [])]

        def near(kind: str, within: float) -> bool:
            return any(
                n == kind and np.linalg.norm(self.xy[j] - self.xy[k]) < within for j, n in enumerate(h.object_names)
            )

        tall = h.object_sizes is not None and h.object_sizes[k][2] > 1.5
        if name == "cabinet":
            out += ["wardrobe", "armoire"] if room == "bedroom" and tall else []
            out += ["bathroom cabinet"] if room == "bathroom" else []
            out += ["TV stand", "TV cabinet"] if near("tv", 0.35) else []
        if name == "sink" and room in ("bathroom", "laundry room"):
            out += ["bathroom sink"] if room == "bathroom" else ["laundry sink", "utility sink"]
        if name == "chair" and near("dining table", 1.1):
            out += ["dining chair"]
        if name == "desk" and near("computer monitor", 0.5):
            out += ["computer desk"]
        if name == "cabinet" and room == "dining room" and not tall:
            out += ["sideboard", "buffet"]
        if name == "table lamp":
            out += ["desk lamp"] if near("desk", 0.6) else ["bedside lamp", "reading lamp"] if room == "bedroom" else []
        if name == "stool" and room == "kitchen":
            out += ["kitchen stool", "bar stool"]
        if name == "dining table" and room == "kitchen":
            out += ["kitchen table"]
        if name == "sofa" and h.object_sizes is not None and h.object_sizes[k][0] < 1.95:
            out += ["loveseat"]
        return out

    # Objects.
    @_per_instance
    def matches(self, surface: str, room: int | None = None) -> list[int]:
        """Objects a bare 'the <surface>' could mean (in ``room``, if given)."""
        h = self.h
        return [k for k, s in enumerate(self.surfaces) if surface in s and (room is None or h.object_rooms[k] == room)]

    def _attributes(self, obj: int, rivals: list[int], surface: str) -> list[str]:
        """'the red chair', 'the wooden chair', 'the larger chair', 'the picture with the brown frame' ...: what obj
        has and none of the rivals has."""
        name, sizes = self.h.object_names[obj], self.h.object_sizes
        looks, sized = [], []  # colour and material words (of the frame, for framed things); size words
        c = self.colour[obj]
        if c and all(self.colour[r] != c and np.linalg.norm(self.rgb[r] - self.rgb[obj]) > 0.15 for r in rivals):
            looks += COLOUR_WORDS.get(c, [c])
        m = self.material[obj]
        if m and all(self.material[r] is not None and self.material[r] != m for r in rivals):
            looks += MATERIAL_WORDS.get(m, [m]) + (["upholstered"] if m == "fabric" and name in UPHOLSTERED else [])
        f = self.finish[obj]
        if f in FINISHES and all(self.finish[r] is not None and self.finish[r] != f for r in rivals):
            looks += FINISHES[f]
        if sizes is not None and rivals:
            vol = [float(np.prod(sizes[k])) for k in (obj, *rivals)]
            z = [float(sizes[k][2]) for k in (obj, *rivals)]
            for ok, words in (
                (vol[0] > 1.3 * max(vol[1:]), ("larger", "largest")),
                (vol[0] * 1.3 < min(vol[1:]), ("smaller", "smallest")),
                (z[0] > max(z[1:]) + 0.25 and z[0] > 1.2 * max(z[1:]), ("taller", "tallest")),
                (z[0] + 0.25 < min(z[1:]) and z[0] * 1.2 < min(z[1:]), ("lower", "lowest")),
            ):
                if ok:  # a comparative against one rival, a superlative against several
                    sized.append(f"<{words[len(rivals) > 1]}>")
        word = self.size_word[obj]
        if word and all(self.size_word[r] != word for r in rivals):
            sized.append(word)
        if name in FRAMED:
            return [f"the {surface} with the {w} frame" for w in looks] + [f"the {w} {surface}" for w in sized]
        return [f"the {w} {surface}" for w in looks + sized]

    def _refs(self, room: int, exclude: set[int]) -> list[tuple[int, str]]:
        """Objects of the room that 'the <surface>' names on their own there (to relate others to)."""
        out = []
        for k in self.landmark_objects(room):
            if k in exclude:
                continue
            s = self.surfaces[k][0]
            if self.matches(s, room) == [k]:
                out.append((k, f"the {s}"))
        return out

    def _relations(self, obj: int, rivals: list[int], surface: str) -> list[str]:
        """'the chair closest to the window', 'the lamp between the sofa and the bookshelf' ... true of obj and
        of none of the rivals (in the same room)."""
        room = self.h.object_rooms[obj]
        refs = self._refs(room, {obj, *rivals})
        group = [obj, *rivals]
        out = []
        for ref, name in refs:
            d = np.linalg.norm(self.xy[group] - self.xy[ref], axis=1)
            order = np.argsort(d)
            if group[order[0]] == obj and d[order[1]] - d[order[0]] > 0.5:
                out.append(f"the {surface} <rel_clause> <closest> {name}")
            if group[order[-1]] == obj and d[order[-1]] - d[order[-2]] > 0.8:
                out.append(f"the {surface} <rel_clause> <furthest> {name}")
        for i, (a, na) in enumerate(refs):
            for b, nb in refs[i + 1 :]:
                if [k for k in group if self._between(k, a, b)] == [obj]:
                    out.append(f"the {surface} <rel_clause> <lies_between> {na} and {nb}")
        return out

    def support(self, k: int) -> int | None:
        """The object that k stands on (the nearest in plan of the kinds it is placed on), if any."""
        supports = ON_TOP.get(self.h.object_names[k], ((), 0))[0]
        cands = [j for j, n in enumerate(self.h.object_names) if n in supports]
        if not cands:
            return None
        d = np.linalg.norm(self.xy[cands] - self.xy[k], axis=1)
        return cands[int(np.argmin(d))] if d.min() < 0.6 else None

    def _between(self, k: int, a: int, b: int) -> bool:
        ab = self.xy[b] - self.xy[a]
        n = float(np.linalg.norm(ab))
        if not 0.8 < n < 5.0:
            return False
        t = float((self.xy[k] - self.xy[a]) @ ab) / n**2
        rel = self.xy[k] - self.xy[a]
        off = abs(float(ab[0] * rel[1] - ab[1] * rel[0])) / n
        return 0.25 < t < 0.75 and off < 0.6

    @_per_instance
    def objects(self, obj: int, in_room: bool = True) -> list[str]:
        """Phrases that single out obj among the objects of its room (``in_room``, for a reader who knows the
        room) or of the house; empty when none does."""
        room = self.h.object_rooms[obj]
        out = []
        for surface in self.surfaces[obj]:
            rivals = [k for k in self.matches(surface, room if in_room else None) if k != obj]
            s = self.support(obj)
            on = f"the {surface} <on_top> the {self.surfaces[s][0]}" if s is not None else None
            if not rivals:
                out.append(f"the {surface}")
                out += self._attributes(obj, [], surface)
                out += [on] if on else []
                out += [f"the {surface} <on_wall>"] if self.h.object_names[obj] in HANGING else []
            else:
                out += self._attributes(obj, rivals, surface)
                if on and all(
                    (t := self.support(r)) is None or self.surfaces[t][0] != self.surfaces[s][0] for r in rivals
                ):
                    out.append(on)
                if all(self.h.object_rooms[r] == room for r in rivals):
                    out += self._relations(obj, rivals, surface)
        out += self._door_to(obj, in_room)
        if not in_room and not out:
            out = [f"{p} in {r}" for p in self.objects(obj) for r in self.rooms(room)]
        return out

    @_per_instance
    def door_rooms(self, k: int) -> frozenset[int]:
        """The rooms a door joins: its own, and those of the viewpoints right by it (the layout puts one 0.75 m
        beyond each side of every door where there is room)."""
        h = self.h
        near = np.linalg.norm(np.asarray(h.positions, dtype=np.float64)[:, :2] - self.xy[k], axis=1) < 0.8
        return frozenset({h.object_rooms[k], *(h.vp_room[v] for v in np.nonzero(near)[0])})

    def _door_to(self, k: int, in_room: bool) -> list[str]:
        """'the door to the kitchen': a door named by the room beyond it, where no other door (of its room, or of
        the house) joins the same two rooms."""
        h = self.h
        if h.object_names[k] != "door" or len(self.door_rooms(k)) != 2:
            return []
        pair = self.door_rooms(k)
        doors = [j for j, n in enumerate(h.object_names) if n == "door" and j != k]
        if any(self.door_rooms(j) == pair for j in doors if not in_room or h.object_rooms[j] == h.object_rooms[k]):
            return []
        out = []
        for r in pair - {h.object_rooms[k]}:
            for name in self.rooms(r)[:3]:
                out += [f"the door to {name}", f"the door leading to {name}", f"the door into {name}"]
        return out

    @_per_instance
    def plain(self, obj: int) -> list[str]:
        """Names of an object that are true of it but need not single it out: 'the chair', 'the red chair'."""
        words = self.surfaces[obj]
        out = [f"the {words[0]}"] * 4 + [f"the {w}" for w in words[1:]]
        adjectives = [*COLOUR_WORDS.get(self.colour[obj], [self.colour[obj]] if self.colour[obj] else [])]
        adjectives += FINISHES.get(self.finish[obj], []) + ([self.size_word[obj]] if self.size_word[obj] else [])
        adjectives += MATERIAL_WORDS.get(self.material[obj], [])
        if self.h.object_names[obj] not in FRAMED:
            out += [f"the {a} {w}" for a in adjectives for w in words[:2]]
        return out

    def fallback(self, obj: int) -> str:
        """What to call an object that nothing singles out: 'one of the chairs'."""
        return f"one of the {plural(self.surfaces[obj][0])}"

    # Rooms.
    @_per_instance
    def room_words(self, room: int) -> list[str]:
        """Nouns for a room: its type's words, plus 'TV room' or 'kitchenette' where its contents or size say so."""
        h = self.h
        kind = h.room_types[room]
        words = list(_words_for(kind, ROOM_WORDS))
        if kind == "living room" and "tv" in {h.object_names[k] for k in self.landmark_objects(room)}:
            words += ["TV room"] if not any("TV room" in _words_for(t, ROOM_WORDS) for t in h.room_types) else []
        if kind == "kitchen" and self.area.get(room, 99) < 9:
            words.append("kitchenette")
        return words

    @_per_instance
    def room_facts(self, room: int) -> dict[tuple, list[str]]:
        """What is true of a room, keyed by the fact, each with the words that say it after the room's noun: its
        storey, a neighbouring room type, a kind of furnishing (of a colour), at least n of a kind, its floor."""
        h = self.h
        facts: dict[tuple, list[str]] = {}
        lv = self.levels[room]
        if len(set(self.levels)) > 1:
            facts["level", lv] = [f"on {f}" for f in FLOORS.get(lv, [f"level {lv + 1}"])]
            facts["level", lv] += ["upstairs"] if lv == max(self.levels) else ["downstairs"] if lv == 0 else []
        for nb in sorted(self.adjacent[room]):
            t = h.room_types[nb]
            one = h.room_types.count(t) == 1  # the only one of its kind, else one of several ("an office")
            names = [f"the {w}" if one else indefinite(f"the {w}") for w in (*_words_for(t, ROOM_WORDS)[:2], t)]
            facts["next", t] = [f"next to {n}" for n in names[:-1]] + [f"beside {names[-1]}"]
        counts: dict[str, int] = {}
        for k in self.landmark_objects(room):
            noun = head_noun(h.object_names[k])
            counts[noun] = counts.get(noun, 0) + 1
            word = _words_for(h.object_names[k], OBJECT_WORDS)[0]
            if self.colour[k] and noun not in ("door", "window"):
                facts["colour", self.colour[k], noun] = [f"with the {self.colour[k]} {word}"]
        for noun, n in counts.items():
            word = _words_for(noun, OBJECT_WORDS)[0]
            if noun not in ("door", "window", "picture"):
                facts["has", noun] = (
                    [f"with the {word}", f"that has the {word}"] if n == 1 else [f"with the {plural(word)}"]
                )
            for m in range(2, min(n, 4) + 1):  # 'with two windows' holds of every room with at least two
                facts["count", noun, m] = [f"with {NUMBERS[m]} {plural(word)}"]
        k = self.floors.get(room)
        if k is not None and self.colour[k]:
            facts["floor", self.colour[k]] = [f"with the {self.colour[k]} floor"]
        return facts

    @_per_instance
    def rooms(self, room: int) -> list[str]:
        """Phrases that single out a room in the house: its type where that is unique, else the type with one fact
        (or two together) that no other room of the type has, or its size; empty where nothing does."""
        h = self.h
        words = self.room_words(room)
        twins = [r for r, t in enumerate(h.room_types) if t == h.room_types[room] and r != room]
        elsewhere = {h.object_names[k] for r in range(len(h.room_types)) if r != room for k in self.landmark_objects(r)}
        only_here = sorted({h.object_names[k] for k in self.landmark_objects(room)} - elsewhere - {"door", "window"})
        with_one = [f"the room with the {_words_for(n, OBJECT_WORDS)[0]}" for n in only_here[:1]]
        if not twins:
            return [f"the {w}" for w in words] * 3 + with_one
        mine, theirs = self.room_facts(room), [set(self.room_facts(t)) for t in twins]
        out = list(with_one)
        for fact, said in mine.items():
            if all(fact not in th for th in theirs):
                out += [f"the {w} {p}" for w in words for p in said]
        lv = self.levels[room]
        if ("level", lv) in mine and all(self.levels[t] != lv for t in twins):
            out += [f"the {'upstairs' if lv else 'downstairs'} {w}" for w in words]
        if room in self.area and all(t in self.area for t in twins):
            a, others = self.area[room], [self.area[t] for t in twins]
            if a > 1.3 * max(others):
                out += [f"the {'larger' if len(twins) == 1 else 'largest'} {w}" for w in words]
                out += ["the <master>"] if h.room_types[room] == "bedroom" else []
            if a * 1.3 < min(others):
                out += [f"the {'smaller' if len(twins) == 1 else 'smallest'} {w}" for w in words]
        if len(out) > len(with_one):
            return out
        facts = sorted(mine)
        for i, f1 in enumerate(facts):  # two facts that together no twin has
            for f2 in facts[i + 1 :]:
                if f1[0] != f2[0] and all(not (f1 in th and f2 in th) for th in theirs):
                    p1, p2 = mine[f1][0], mine[f2][0]
                    out += [
                        f"the {w} {p1} {'and' + p2[4:] if p1.startswith('with') and p2.startswith('with') else p2}"
                        for w in words[:2]
                    ]
            if len(out) >= 6:
                break
        return out

    def floor(self, room: int) -> list[str]:
        """Names of the storey a room is on."""
        lv = self.levels[room]
        return FLOORS.get(lv, [f"level {lv + 1}"])


@dataclass(frozen=True)
class Pass:
    """An object passed while walking an edge of a path, on one side of the walking direction."""

    obj: int
    edge: int
    along: float  # metres from the start of the path
    side: str  # "left" or "right"
    lateral: float  # metres from the walked line


GOAL_REACH = 0.8  # metres before (or past) the goal along the last edge that count as 'at the goal'


class Route:
    """What a walker meets along a path: edge headings, turn classes, legs (runs of edges without a turn of 60
    degrees or more),
    rooms, storey changes and the objects passed on each side (visible from the edge's ends).

    An object counts as passed on a side when its centre projects inside an edge (25 cm clear of its ends) at
    0.4 to 2.5 m from the line; objects near an edge's end or near those lateral bounds are ``unsure``, so that
    a count ("the second door on your left") is only said where no object of the class is doubtful. Objects
    within ``GOAL_REACH`` of the goal along the last edge are where the walker stops: neither passed nor unsure.
    """

    def __init__(self, house: HouseTasks, path: list[int], heading: float | None, ref: Referrer):
        self.h, self.path, self.ref = house, path, ref
        pos = np.asarray(house.positions, dtype=np.float64)[path]
        self.headings = [_heading(a, b) for a, b in zip(pos, pos[1:])]
        self.start_heading = self.headings[0] if heading is None else heading
        prev = [self.start_heading, *self.headings[:-1]]
        self.angles = [float(np.degrees(_wrap(h - p))) for h, p in zip(self.headings, prev)]  # + is right
        self.turns = [turn_class(np.radians(a)) for a in self.angles]
        self.rooms = [house.vp_room[v] for v in path]
        seg = np.linalg.norm(np.diff(pos[:, :2], axis=0), axis=1)
        self.arc = np.r_[0.0, np.cumsum(seg)]
        self.legs: list[list[int]] = []
        for k, (kind, _) in enumerate(self.turns):
            if k == 0 or kind in ("turn", "around"):  # slight bends stay inside a leg
                self.legs.append([])
            self.legs[-1].append(k)
        self.passes, self.unsure, self.through, self.overhead, self.at_goal = self._passes(pos)

    def _visible(self, obj: int, vp: int) -> bool:
        h = self.h
        return obj in h.seen.get(vp, {}) or h.object_rooms[obj] == h.vp_room[vp]

    def _candidates(self) -> list[int]:
        h = self.h
        return [k for k, n in enumerate(h.object_names) if n not in LANDMARK_SKIP]

    def _passes(self, pos: np.ndarray):
        """(passes, unsure objects, {edge: a door walked through}, {edge: [a rug walked over or a ceiling lamp
        walked under]}, objects by the goal)."""
        passes, unsure, through, overhead, at_goal = [], set(), {}, {}, set()
        cands = self._candidates()
        flat = [k for k, n in enumerate(self.h.object_names) if n in OVERHEAD]
        for e, (a, b) in enumerate(zip(self.path, self.path[1:])):
            last = e == len(self.path) - 2
            d = pos[e + 1, :2] - pos[e, :2]
            L = float(np.linalg.norm(d))
            u = d / L
            right = np.array([u[1], -u[0]])
            for k in cands:
                if not (self._visible(k, a) or self._visible(k, b)):
                    continue
                rel = self.ref.xy[k] - pos[e, :2]
                t, lat = float(rel @ u), float(rel @ right)
                if last and t > L - GOAL_REACH and abs(lat) < 3.0:
                    at_goal.add(k)  # where the walker stops: not passed
                    continue
                inside, near = 0.25 < t < L - 0.25, -0.6 < t < L + 0.6
                if inside and 0.4 < abs(lat) < 2.5:
                    passes.append(Pass(k, e, float(self.arc[e]) + t, "right" if lat > 0 else "left", abs(lat)))
                elif inside and abs(lat) <= 0.15 and self.h.object_names[k] == "door":
                    through[e] = k
                elif near and abs(lat) < 3.0:
                    unsure.add(k)
            for k in flat:
                rel = self.ref.xy[k] - pos[e, :2]
                if (
                    0.5 < float(rel @ u) < L - 0.5
                    and abs(float(rel @ right)) < 0.5
                    and self.h.object_rooms[k]
                    in (
                        self.rooms[e],
                        self.rooms[e + 1],
                    )
                ):
                    overhead.setdefault(e, []).append(k)
        for k in {p.obj for p in passes}:
            if len({p.side for p in passes if p.obj == k}) > 1:
                unsure.add(k)
        passes.sort(key=lambda p: p.along)
        return passes, unsure - at_goal, through, overhead, at_goal

    def countable(self, surface: str, exclude: tuple[int, ...] = ()) -> bool:
        """Whether every object that 'the <surface>' may name is clearly passed on one side or clearly not
        passed, so that counting them along the path is true."""
        return not (set(self.ref.matches(surface)) & self.unsure) - set(exclude)

    def side_passes(self, surface: str, side: str, before: float = np.inf) -> list[Pass]:
        """First passes of distinct objects named by surface on one side, before an arc length, in order."""
        objs = set(self.ref.matches(surface))
        out, seen = [], set()
        for p in self.passes:
            if p.obj in objs and p.side == side and p.along < before and p.obj not in seen:
                seen.add(p.obj)
                out.append(p)
        return out

    def level_change(self, j: int) -> int:
        """Storeys climbed (positive) or descended between node j - 1 and node j."""
        lv = self.ref.levels
        return lv[self.rooms[j]] - lv[self.rooms[j - 1]]


def _distance(metres: float, g: Grammar) -> str:
    """'about three meters', 'roughly ten feet' ... for a walked distance; 'a few steps' under 1.5 m."""
    if metres < 1.5:
        return g("<briefly>")
    n, unit = g.pick(
        [
            (round(metres), "meters"),
            (round(metres), "metres"),
            (round(metres / 0.7), "steps"),
            (round(metres / 0.75), "paces"),
            (round(metres * 3.28 / 5) * 5, "feet"),
            (round(metres * 1.09), "yards"),
        ]
    )
    if unit in ("steps", "paces") and n in (6, 12) and g.chance(0.5):
        return f"{g('<about>')} {'half a dozen' if n == 6 else 'a dozen'} {unit}"
    return f"{g('<about>')} {NUMBERS[n] if n < len(NUMBERS) else n} {unit}"


class Writer:
    """The three R2R styles and the REVERIE phrasings for one house, drawing every choice from one generator."""

    def __init__(self, house: HouseTasks, rng: np.random.Generator):
        self.h, self.g = house, Grammar(rng)
        self.ref = Referrer(house, rng)
        self.names: dict[tuple[str, int], str] = {}  # the current instruction's phrase for a room / object
        self.route: Route | None = None  # the path being described
        self.relative = False  # whether the instruction follows the route (so that 'the next bedroom' is clear)
        self._walks: dict[int, dict[int, float]] = {}  # walking distances from a start viewpoint

    def room(self, r: int) -> str:
        """The phrase for a room, chosen at its first mention in an instruction: one that singles it out in the
        house, else one that does so on the route ('the hallway you are in', 'the next bedroom', 'the nearest
        bathroom'); later mentions call it by its noun where no other room of that noun was named."""
        if ("room", r) in self.names:  # 'the bedroom' again, unless another bedroom came up
            first = self.names["room", r]
            noun = next((w for w in self.ref.room_words(r) if w in first), self.ref.room_words(r)[0])
            kind = self.h.room_types[r]
            others = [k for k in self.names if k[0] == "room" and k[1] != r and self.h.room_types[k[1]] == kind]
            return first if others else f"the {noun}"
        g, found = self.g, self.ref.rooms(r)
        self.names["room", r] = g(g.pick(found or self.on_route(r)))
        return self.names["room", r]

    def on_route(self, r: int) -> list[str]:
        """Names that single out a room on the current route: where the walker starts, the next one entered (in a
        route-following instruction), the nearest of its type from the start, the one off the room before it;
        'one of the bedrooms' where none does."""
        route, words, g = self.route, self.ref.room_words(r)[:2], self.g
        if r == route.rooms[0]:
            return [f"the {w} you are in" for w in words] + [f"this {w}" for w in words] + [f"the current {words[0]}"]
        out = [f"the next {w}" for w in words] + [f"another {w}" for w in words] if self.relative else []
        if r in route.rooms and r == route.rooms[-1]:
            if self._nearest(route, r):
                out += [f"the nearest {w}" for w in words] + [f"the closest {words[0]}", f"the {words[0]} nearest you"]
            before = route.rooms[route.rooms.index(r) - 1]
            if self.ref.rooms(before):
                out += [f"the {w} off {g(g.pick(self.ref.rooms(before)))}" for w in words]
            for k in self.ref.landmark_objects(r):  # a room holding an object that is one of a kind in the house
                out += [f"the {w} with {g(p)}" for p in self.ref.objects(k, False)[:2] for w in words[:1]]
        return out or [f"one of the {plural(w)}" for w in words]

    def _nearest(self, route: Route, r: int) -> bool:
        """Whether room r is, by walking distance from the start, clearly the nearest room of its type."""
        h = self.h
        if route.path[0] not in self._walks:
            self._walks[route.path[0]] = nx.single_source_dijkstra_path_length(h.graph, route.path[0])
        far = self._walks[route.path[0]]

        def reach(room: int) -> float:
            return min((d for v, d in far.items() if h.vp_room[v] == room), default=np.inf)

        twins = [t for t, kind in enumerate(h.room_types) if kind == h.room_types[r] and t != r]
        return reach(r) + 1.0 < min((reach(t) for t in twins), default=np.inf)

    def obj(self, k: int) -> str:
        """The phrase for an object that singles it out in its room, chosen once per instruction ('one of the
        chairs' where nothing does)."""
        if ("obj", k) not in self.names:
            found = self.ref.objects(k)
            self.names["obj", k] = self.g(self.g.pick(found)) if found else self.ref.fallback(k)
        return self.names["obj", k]

    def seen(self, k: int) -> str:
        """The phrase for an object the walker sees where the instruction places it (on your left, at the turn),
        so that it need not be unique: its name, perhaps with its colour, finish or size."""
        if ("seen", k) not in self.names:
            self.names["seen", k] = self.g(self.g.pick(self.ref.plain(k)))
        return self.names["seen", k]

    # Facts at the goal.
    def goal_object(self, route: Route) -> int | None:
        return self.ref.nearest_object(route.path[-1])

    def stop(self, route: Route, sentence: bool = False) -> str:
        """The closing sentence: where to stop, from what is true at the goal (the object nearest to it and where
        it is relative to the last walking direction, a count, the room, a doorway, the middle of the room)."""
        h, g, ref = self.h, self.g, self.ref
        goal, room = route.path[-1], route.rooms[-1]
        here = h.positions[goal, :2]
        slots: dict = {"room": self.room(room)}
        if route.rooms[-2] != room:
            slots["entered"] = slots["room"]
        doors = [k for k, n in enumerate(h.object_names) if n == "door"]
        if doors and np.min(np.linalg.norm(ref.xy[doors] - here, axis=1)) < 0.9:
            slots["doorway"] = slots["room"]
        floor = ref.floors.get(room)
        if floor is not None and h.object_sizes is not None:
            if np.linalg.norm(ref.xy[floor] - here) < 0.25 * min(h.object_sizes[floor][:2]):
                slots["middle"] = slots["room"]
        obj = self.goal_object(route)
        slots["target"] = slots["room"]
        if obj is not None:
            names = self.obj(obj)
            placed_only = not ref.objects(obj)  # 'the chair' is clear only as 'on your left', 'in front of you'
            if placed_only:
                names = self.seen(obj)
            hd = route.headings[-1]
            rel = ref.xy[obj] - here
            t, lat = float(rel @ [np.sin(hd), np.cos(hd)]), float(rel @ [np.cos(hd), -np.sin(hd)])
            if not placed_only:
                slots["near"] = slots["target"] = names
            if np.hypot(t, lat) < 1.6 and not placed_only:
                slots["beside"] = names
            if t > 0.3 and abs(lat) < 0.7 * t:
                slots["ahead"] = names
            elif abs(lat) > 0.4 and abs(t) < abs(lat):
                slots["side_obj"], slots["side"] = names, "right" if lat > 0 else "left"
            elif t < -0.3 and obj in {p.obj for p in route.passes}:
                slots["behind"] = names
            slots["count_obj"] = self._stop_count(route, obj, t, lat)
        return g("<final_sentence>" if sentence else "<final>", **slots)

    def _stop_count(self, route: Route, obj: int, t: float, lat: float) -> str | None:
        """'the second door on your left' where the goal is beside the n-th object of its class on that side."""
        if not (abs(t) < GOAL_REACH and 0.4 < abs(lat) < 2.0) or obj in {p.obj for p in route.passes}:
            return None
        side = "right" if lat > 0 else "left"
        surface = head_noun(self.h.object_names[obj])
        if not route.countable(surface) or set(self.ref.matches(surface)) & route.at_goal - {obj}:
            return None
        n = len(route.side_passes(surface, side)) + 1
        if not 2 <= n <= len(ORDINALS):
            return None
        return f"the {ORDINALS[n - 1]} {surface} {self.g('<on_side>', side=side)}"

    # Clauses.
    def turn(self, route: Route, edge: int, gerund: bool = False) -> str:
        """Words for the heading change at the start of an edge, true to its angle ('make a quarter turn' only
        near 90 degrees, 'make a sharp left' only beyond 105)."""
        g = self.g
        kind, side = route.turns[edge]
        if gerund:
            return g(f"<ing_{'slight_' if kind == 'slight' else ''}{side}>" if side else f"<ing_{kind}>")
        a = abs(route.angles[edge])
        if kind == "turn":
            options = [f"<turn_{side}>"] * 5
            options += [f"<quarter_{side}>"] if 75 <= a <= 105 else [f"<sharp_{side}>"] if a > 105 else []
        elif kind == "slight":
            options = [f"<slight_{side}>"] * 6 + ([f"<exact_slight_{side}>"] if 38 <= a <= 52 else [])
        elif kind == "around" and a < 165:
            options = ["<around>"] * 4 + [f"<around_{'right' if route.angles[edge] > 0 else 'left'}>"]
        else:
            options = [f"<{kind}>"]
        return g(g.pick(options))

    def _landmark(self, route: Route, leg: list[int], used: set[int]) -> str | None:
        """A clause about an object passed on the leg: with its side, walked between with another, a door to
        ignore, or one to look out for."""
        g = self.g
        cands = [p for p in route.passes if p.edge in leg and p.obj not in used]
        if not cands:
            return None
        for p in cands:
            other = [q for q in cands if q.side != p.side and abs(q.along - p.along) < 1.0 and q.obj != p.obj]
            if other and g.chance(0.3):
                q = other[0]
                used.update((p.obj, q.obj))
                a, b = self.ref.surfaces[p.obj][0], self.ref.surfaces[q.obj][0]
                pair = f"the two {plural(a)}" if a == b else f"{self.seen(p.obj)} and {self.seen(q.obj)}"
                return f"{g('<walk>')} {g('<between>')} {pair}"
        p = g.pick(cands)
        used.add(p.obj)
        name, side = self.seen(p.obj), p.side
        surface = self.ref.surfaces[p.obj][0]
        if head_noun(self.h.object_names[p.obj]) == "door" and g.chance(0.5):
            return g("<ignore>", obj=f"the {surface}", side=side)
        if p.lateral < 0.9 and g.chance(0.4):
            return g("<watch>", obj=name)
        if p.lateral < 1.2 and self.h.object_names[p.obj] in LONG and g.chance(0.4):
            return g("<along>", obj=name)
        if g.chance(0.15):
            return g("<keep_side>", obj=name, side=side, other="left" if side == "right" else "right")
        return g.pick(
            [
                f"{g('<pass>')} {name} {g('<on_side>', side=side)}",
                f"{g('<pass>')} {name}",
                f"{g('<walk>')} {g('<past>')} {name}",
                f"{g('<walk>')} with {name} {g('<on_side>', side=side)}",
                f"keep {name} {g('<on_side>', side=side)}",
                g("<see>", obj=name, a_obj=indefinite(f"the {surface}"), side=side),
            ]
        )

    def _count(self, route: Route, leg: list[int]) -> str | None:
        """'pass two doors on your left' where the leg passes several objects of one class on one side."""
        for p in route.passes:
            if p.edge not in leg:
                continue
            surface = head_noun(self.h.object_names[p.obj])
            run = [q for q in route.side_passes(surface, p.side) if q.edge in leg]
            if len(run) >= 2 and route.countable(surface):
                count = (
                    NUMBERS[len(run)]
                    if len(run) > 2 or self.g.chance(0.7)
                    else self.g.pick(["a pair of", "a couple of"])
                )
                return self.g("<count_pass>", count=count, plural=plural(surface), side=p.side)
        return None

    def _turn_place(self, route: Route, leg: list[int], used: set[int]) -> str | None:
        """Where the turn that starts a leg happens: at the top of the stairs, as a room is entered, after the
        n-th door on a side, or at an object by the turning point."""
        g, ref = self.g, self.ref
        node = leg[0]
        options = []
        climb = route.level_change(node)
        prev = next(leg_ for leg_ in reversed(route.legs) if leg_[0] < node)
        if route.rooms[prev[0]] == route.rooms[node] and self._at_end(route, prev):
            options.append(g("<end_of>", room=self.room(route.rooms[node])))
        if climb:
            options.append(g("<top_stairs>" if climb > 0 else "<bottom_stairs>"))
        elif route.rooms[node] != route.rooms[node - 1]:
            options.append(g("<on_entering>", room=self.room(route.rooms[node])))
        for side in ("left", "right"):
            for surface in ("door", "window", "picture"):
                before = route.side_passes(surface, side, before=route.arc[node])
                if (
                    before
                    and len(before) <= len(ORDINALS)
                    and route.arc[node] - before[-1].along < 2.0
                    and route.countable(surface)
                ):
                    options.append(f"after the {ORDINALS[len(before) - 1]} {surface} {g('<on_side>', side=side)}")
        near = ref.nearest_object(route.path[node], exclude=used)
        if near is not None and np.linalg.norm(ref.xy[near] - self.h.positions[route.path[node], :2]) < 1.5:
            used.add(near)
            options.append(f"{g('<at_node>')} {self.seen(near)}")
        return g.pick(options) if options else None

    def _enter(self, route: Route, j: int) -> str:
        """Moving from node j - 1 into another room at node j (up or down the stairs where the storey changes),
        sometimes saying what the room holds."""
        g = self.g
        room = self.room(route.rooms[j])
        contents = self.contents(route.rooms[j]) if " with" not in room and " has" not in room else None
        if contents and not route.level_change(j) and g.chance(0.2):
            return f"{g('<go_in>')} {room}, {g('<contents>', contents=contents)}"
        return self._go_into(route, j)

    def contents(self, room: int) -> str | None:
        """'a sofa and two chairs': a few of the kinds of landmark the room holds, with their counts."""
        g, h = self.g, self.h
        counts: dict[str, int] = {}
        for k in self.ref.landmark_objects(room):
            if head_noun(h.object_names[k]) not in ("door", "window"):
                counts[h.object_names[k]] = counts.get(h.object_names[k], 0) + 1
        if not counts:
            return None
        kinds = sorted(counts)
        chosen = [kinds[i] for i in g.rng.permutation(len(kinds))[: int(g.rng.integers(1, 4))]]
        items = []
        for kind in chosen:
            w = g.pick(_words_for(kind, OBJECT_WORDS)[:2])
            items.append(indefinite(w) if counts[kind] == 1 else f"{NUMBERS[min(counts[kind], 15)]} {plural(w)}")
        return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]

    def _go_into(self, route: Route, j: int) -> str:
        g, ref = self.g, self.ref
        room, prev = self.room(route.rooms[j]), self.room(route.rooms[j - 1])
        door = route.through.get(j - 1)
        if door is not None and g.chance(0.3):
            return f"{g('<walk>')} through {self.seen(door)} into {room}"
        climb = route.level_change(j)
        if climb:
            stairs = g("<up>" if climb > 0 else "<down_stairs>", floor=ref.floor(route.rooms[j]))
            return g.pick(
                [
                    f"{stairs} {g('<and>')} {g('<go_in>')} {room}",
                    f"{stairs} to {room}",
                    f"{stairs}, arriving in {room}",
                    f"{stairs} into {room}",
                ]
            )
        return g.pick(
            [
                f"{g('<go_in>')} {room}",
                f"{g('<go_in>')} {room}",
                f"{g('<walk>')} through {g('<door>')} into {room}",
                f"{g('<exit>')} {prev} {g('<and>')} {g('<go_in>')} {room}",
                f"{g('<exit>')} {prev} into {room}",
                f"go through {g('<door>')} to {room}",
                f"{g('<walk>')} {g('<towards>')} {room} and {g('<go_in>')} it",
            ]
        )

    def _stay(self, route: Route, leg: list[int]) -> str:
        """Walking a leg inside one room: across it, to its far end, over a rug or under a lamp, a distance."""
        g = self.g
        room = route.rooms[leg[0]]
        name = self.room(room)
        metres = route.arc[leg[-1] + 1] - route.arc[leg[0]]
        overhead = [k for e in leg for k in route.overhead.get(e, [])]
        if overhead and g.chance(0.5):
            k = g.pick(overhead)
            return g(OVERHEAD[self.h.object_names[k]], obj=self.seen(k))
        if metres > 2.0 and self._at_end(route, leg) and g.chance(0.5):
            return g("<to_end>", room=name)
        if self.h.room_types[room] in HALL_LIKE:
            return g.pick(
                [f"{g('<walk>')} {g('<down>')} {name}", f"follow {name}", f"{g('<walk>')} {_distance(metres, g)}"]
            )
        return g.pick(
            [
                f"{g('<walk>')} {g('<manner>')} {g('<across>')} {name}",
                f"cross {name}",
                f"{g('<walk>')} {_distance(metres, g)}",
                f"{g('<walk>')} {g('<forward>')} {_distance(metres, g)}",
                f"continue {g('<forward>')}",
            ]
        )

    def _at_end(self, route: Route, leg: list[int]) -> bool:
        """Whether the leg ends at the viewpoint of its room that lies furthest along the walking direction."""
        h = self.h
        end = route.path[leg[-1] + 1]
        room = h.vp_room[end]
        hd = route.headings[leg[-1]]
        u = np.array([np.sin(hd), np.cos(hd)])
        others = [v for v in h.graph.nodes if h.vp_room[v] == room]
        reach = (np.asarray(h.positions, dtype=np.float64)[others, :2] - h.positions[end, :2]) @ u
        return route.rooms[leg[0]] == room and float(reach.max()) < 0.3

    def _avoid(self, route: Route, leg: list[int]) -> str | None:
        """'don't go into the kitchen': a room next to one the leg walks through that the path never enters."""
        near = {r for j in range(leg[0], leg[-1] + 2) for r in self.ref.adjacent[route.rooms[j]]} - set(route.rooms)
        near = {r for r in near if self.ref.rooms(r)}
        return self.g("<avoid>", room=self.room(self.g.pick(sorted(near)))) if near else None

    def _until(self, route: Route, leg: list[int]) -> str | None:
        """'until you reach the sofa': an object right by the leg's last node, ahead in the walking direction."""
        h, ref = self.h, self.ref
        node = route.path[leg[-1] + 1]
        obj = ref.nearest_object(node)
        if obj is None or obj in (self.goal_object(route),):
            return None
        hd = route.headings[leg[-1]]
        rel = ref.xy[obj] - h.positions[node, :2]
        if np.linalg.norm(rel) > 1.6 or float(rel @ [np.sin(hd), np.cos(hd)]) < -0.2:
            return None
        return self.g("<until>", x=self.seen(obj))

    def _start(self, route: Route) -> str | None:
        """An orientation at the start: what the walker faces, has behind them or on one side."""
        h, g, ref = self.h, self.g, self.ref
        s = route.path[0]
        slots: dict = {}
        for k in ref.landmark_objects(h.vp_room[s]):
            rel = ref.xy[k] - h.positions[s, :2]
            if not 0.8 < float(np.linalg.norm(rel)) < 5.0:
                continue
            delta = _wrap(_heading(np.zeros(2), rel) - route.start_heading)
            if abs(delta) < np.deg2rad(20):
                slots.setdefault("facing", self.seen(k))
            elif abs(delta) > np.deg2rad(160) and route.turns[0][0] == "straight":
                slots.setdefault("behind_start", self.seen(k))
            elif np.deg2rad(70) < abs(delta) < np.deg2rad(110) and "side_start" not in slots:
                slots["side_start"], slots["side"] = self.seen(k), "right" if delta > 0 else "left"
        rule = {"facing": "<facing>", "behind_start": "<with_behind>", "side_start": "<with_side>"}
        options = [k for k in rule if slots.get(k)]
        return g(rule[g.pick(options)], **slots) if options else None

    def _join(self, parts: list[str], joiner: str = "<and>") -> str:
        """Clauses joined by random conjunctions (tidy removes the space left before punctuation)."""
        text = parts[0]
        for p in parts[1:]:
            text += f" {self.g(joiner)} {p}"
        return text

    # The three R2R styles.
    def step_by_step(self, route: Route) -> str:
        """Turns (and where they happen), then per leg the room entered or a landmark passed."""
        g, self.relative = self.g, True
        used = {o for o in [self.goal_object(route)] if o is not None}
        legs = []
        for i, leg in enumerate(route.legs):
            turn, prefix = self.turn(route, leg[0]), ""
            entered = [j for j in range(leg[0] + 1, leg[-1] + 2) if route.rooms[j] != route.rooms[j - 1]]
            if i and route.through.get(leg[0]) is not None and entered[:1] == [leg[0] + 1] and g.chance(0.4):
                turn = g("<turn_door>", turn=turn)  # the door is where the walker turns to
            if i == 0:
                start = self._start(route) if g.chance(0.25) else None
                if start is None and route.turns[0][0] != "straight" and g.chance(0.15):
                    turn = g("<first_turn>", ing=self.turn(route, 0, gerund=True))
                else:
                    turn = f"{g('<opener>')} {start + ', ' if start else ''}{turn}"
            else:
                place = self._turn_place(route, leg, used) if g.chance(0.35) else None
                walked = route.arc[leg[0]] - route.arc[route.legs[i - 1][0]]
                if place is None and walked >= 1.5 and g.chance(0.15):
                    place = f"after {_distance(walked, g)}"
                if place and g.chance(0.5):
                    turn = f"{turn} {place}"
                elif place:
                    prefix, turn = f"{place},", turn
                elif g.chance(0.2):
                    prefix, turn = g("<after_ing>", ing=self.turn(route, leg[0], gerund=True)), ""
            parts = [turn] if turn else []
            if len(entered) > 1:
                rooms = [self.room(route.rooms[j]) for j in (entered[0], entered[-1])]
                parts.append(
                    g.pick(
                        [
                            f"{g('<walk>')} through {rooms[0]} into {rooms[1]}",
                            f"cross {rooms[0]} and {g('<go_in>')} {rooms[1]}",
                        ]
                    )
                )
            elif entered:
                parts.append(self._enter(route, entered[-1]))
            extra, after = None, [e for e in leg if not entered or e >= entered[-1]]  # edges in the room entered
            if after and g.chance(0.2 if entered else 0.75):
                extra = (self._count(route, after) if g.chance(0.4) else None) or self._landmark(route, after, used)
            if extra:
                parts.append(extra)
            if len(parts) <= (1 if turn else 0):
                until = self._until(route, leg) if g.chance(0.35) and leg is not route.legs[-1] else None
                parts.append(self._stay(route, leg) + (f" {until}" if until else ""))
            avoid = self._avoid(route, leg) if g.chance(0.05) else None
            if avoid:
                parts.append(avoid)
            text = self._join(parts)
            if (
                i == 0
                and g.chance(0.12)
                and self.ref.rooms(route.rooms[0])
                and (contents := self.contents(route.rooms[0]))
            ):
                text = g("<start_room>", start=self.room(route.rooms[0]), contents=contents) + ". " + text
            if entered and g.chance(0.1):
                text += ". " + g("<now_in>", room=self.room(route.rooms[entered[-1]])) + "."
            if legs:  # a leg that opens with where it starts ("After turning left, ...") follows a full stop
                text = (". " if prefix or legs[-1].endswith(".") else f" {g('<next>')} ") + f"{prefix} {text}"
            legs.append(text)
        return tidy("".join(legs) + " " + self.stop(route))

    def landmarks(self, route: Route) -> str:
        """A chain of landmarks and rooms in the order met, with few turns."""
        g, self.relative = self.g, True
        if g.chance(0.3):
            return self._summary(route)
        used = {o for o in [self.goal_object(route)] if o is not None}
        parts = [g("<around>")] if route.turns[0][0] == "around" else []
        turned = bool(parts)
        for e in range(len(route.path) - 1):  # in the order met; an edge through a doorway has no landmark
            crossing = route.rooms[e + 1] != route.rooms[e]
            passes = [p for p in route.passes if p.edge == e and p.obj not in used]
            if passes and not crossing and g.chance(0.6):
                p = g.pick(passes)
                used.add(p.obj)
                name = self.seen(p.obj)
                options = [f"{g('<pass>')} {name}", f"{g('<walk>')} {g('<past>')} {name}"]
                parts.append(g.pick(options))
            if not crossing:
                continue
            if route.level_change(e + 1):
                parts.append(self._enter(route, e + 1))
                continue
            room = self.room(route.rooms[e + 1])
            parts.append(
                g.pick(
                    [
                        f"{g('<go_in>')} {room}",
                        f"{g('<walk>')} through {g('<door>')} into {room}",
                        f"{g('<walk>')} {g('<towards>')} {room}",
                        f"head for {room}",
                        f"make for {room}",
                    ]
                )
            )
        if len(parts) == turned:
            parts.append(self._stay(route, route.legs[0]))
        if len(parts) > 4:  # a few of them, in order
            parts = [parts[i] for i in sorted(g.rng.choice(len(parts), 4, replace=False))]
        parts[0] = f"{g('<opener>')} {parts[0]}"
        return tidy(self._join(parts) + " " + self.stop(route))

    def _summary(self, route: Route) -> str:
        """The landmark style as one sentence: 'your route takes you past the sofa, into the kitchen and past
        the fridge', then where to stop."""
        g, self.relative = self.g, True
        goal_obj = self.goal_object(route)
        items, used = [], {goal_obj}
        for e in range(len(route.path) - 1):
            p = next((p for p in route.passes if p.edge == e and p.obj not in used), None)
            if p is not None and route.rooms[e + 1] == route.rooms[e] and g.chance(0.7):
                used.add(p.obj)
                items.append(f"{g('<past>')} {self.seen(p.obj)}")
            if route.rooms[e + 1] != route.rooms[e]:
                climb = route.level_change(e + 1)
                if climb:
                    items.append("up the stairs" if climb > 0 else "down the stairs")
                items.append(f"{g.pick(['into', 'into', 'through the door into'])} {self.room(route.rooms[e + 1])}")
        if not items:
            items = [f"{g('<across>')} {self.room(route.rooms[0])}"]
        joined = (
            items[0] if len(items) == 1 else ", ".join(items[:-1]) + g.pick([" and ", ", and ", ", then "]) + items[-1]
        )
        return tidy(g("<opener>") + " " + g("<summary>", items=joined) + " " + self.stop(route))

    def goal_only(self, route: Route) -> str:
        """Where to end up, with at most the start room, a room on the way and a storey change."""
        g, ref, self.relative = self.g, self.ref, False
        goal_room = route.rooms[-1]
        goal = self.room(goal_room)
        opening = g("<goal_open>", goal=goal)
        vias = [r for r in dict.fromkeys(route.rooms) if r not in (route.rooms[0], goal_room) and ref.rooms(r)]
        climb = sum(route.level_change(j) for j in range(1, len(route.rooms)))
        if climb:
            up = g("<up>" if climb > 0 else "<down_stairs>", floor=ref.floor(goal_room))
            opening = g.pick([f"{up} {g('<and>')} {opening}", f"{opening}; {up} first"])
        elif vias and g.chance(0.3):
            opening += " " + g("<via>", via=self.room(g.pick(vias)))
        elif g.chance(0.25):
            opening = g("<goal_state>", goal=goal) + "."
        length = route.arc[-1]
        if (length < 5 or length > 11) and g.chance(0.25):
            opening = opening.rstrip(".") + ". " + g("<trip>" if length < 5 else "<long_trip>") + "."
        if route.rooms[0] != goal_room and self.ref.rooms(route.rooms[0]) and g.chance(0.4):
            start = self.room(route.rooms[0])
            options = [f"{g('<start_from>', start=start)}, {opening}", f"{g('<you_are_in>', start=start)}. {opening}"]
            if not opening.endswith("."):
                options.append(f"{g('<exit>')} {start} {g('<and>')} {opening}")
            opening = g.pick(options)
        return tidy(opening + " " + self.stop(route, sentence=opening.endswith(".")))

    def r2r(self, path: list[int], heading: float) -> list[str]:
        """Three distinct instructions, one in each style, in random order."""
        route = self.route = Route(self.h, path, heading, self.ref)
        styles = [self.step_by_step, self.landmarks, self.goal_only]
        out: list[str] = []
        for i in self.g.rng.permutation(3):
            out += self._distinct(lambda style=styles[i]: style(route), 1, exclude=out)
        return out

    # REVERIE.
    def reverie(self, path: list[int], obj: int) -> tuple[list[str], list[str]]:
        """Three short instructions naming the target with its room and what singles it out there, and three long
        ones that add the route (the start room, a landmark passed or a room crossed, the stairs)."""
        g, ref, h = self.g, self.ref, self.h
        route = self.route = Route(h, path, None, ref)
        self.relative, room = False, h.object_rooms[obj]
        cls = class_by_mpcat40().get(KINDS[h.object_names[obj]].mpcat40) if h.object_names[obj] in KINDS else None
        verbs = VERBS.get(cls.name, []) + EXTRA_VERBS.get(cls.name, []) if cls else GENERIC_VERBS
        templates, rooms = ref.objects(obj), [g(r) for r in ref.rooms(room)]
        if not rooms and ref.objects(obj, False):  # an object unique in the house lets its room go by its type
            templates, rooms = ref.objects(obj, False), [f"the {w}" for w in ref.room_words(room)]
        targets = [g(t) for t in templates] or self._on_arrival(route, obj) or [ref.fallback(obj)]
        slots = {
            "verb": verbs,
            "verb_it": [verb_it(v) for v in verbs],
            "target": targets,
            "a_target": [indefinite(g(t)) for t in templates if not any(r in t for r in RELATIONS)],
            "room": rooms or self.on_route(room),
            "level": [f"on {f}" for f in FLOORS.get(ref.levels[room], [])] if len(set(ref.levels)) > 1 else None,
        }
        short = self._distinct(lambda: g("<short>", **slots))
        climb = sum(route.level_change(j) for j in range(1, len(path)))
        self.relative = True
        out = next((j for j, r in enumerate(route.rooms) if r != route.rooms[0]), len(path))
        beyond = {e for e in range(out, len(path) - 1) if route.rooms[e + 1] == route.rooms[e]}  # once out of the start
        route_slots = {
            "start": [g(r) for r in ref.rooms(route.rooms[0])],
            "landmark": [self.seen(p.obj) for p in route.passes if p.obj != obj and p.edge in beyond][:3],
            "via": [self.room(r) for r in dict.fromkeys(route.rooms[1:]) if r not in (route.rooms[0], room)],
            "stairs": [g("<up>" if climb > 0 else "<down_stairs>", floor=ref.floor(room))] if climb else None,
        }
        long = self._distinct(lambda: g("<long>", **slots, **route_slots))
        return short, long

    def _on_arrival(self, route: Route, obj: int) -> list[str]:
        """'the chair on your left as you arrive': where the last walking direction tells the target from the
        others of its kind in its room."""
        h, ref = self.h, self.ref
        surface = ref.surfaces[obj][0]
        hd, here = route.headings[-1], h.positions[route.path[-1], :2]

        def side(k: int) -> float:
            return float((ref.xy[k] - here) @ [np.cos(hd), -np.sin(hd)])

        rivals = [k for k in ref.matches(surface, h.object_rooms[obj]) if k != obj]
        out = []
        mine = side(obj)
        if abs(mine) >= 0.4 and all(side(k) * mine < 0 and abs(side(k)) >= 0.4 for k in rivals):
            where = "right" if mine > 0 else "left"
            out += [f"the {surface} on your {where} as you arrive", f"the {surface} to your {where} when you get there"]
        d = np.linalg.norm(ref.xy[[obj, *rivals]] - here, axis=1)
        if len(d) > 1 and d[0] + 0.5 < d[1:].min():
            out += [f"the {surface} closest to where you stop", f"the {surface} nearest to you when you arrive"]
        return out

    def _distinct(self, write, n: int = 3, exclude: list[str] = (), tries: int = 30) -> list[str]:
        """``n`` distinct texts from ``write`` (each with fresh names), none of them in ``exclude``."""
        out: list[str] = []
        for _ in range(tries):
            self.names = {}
            text = tidy(write())
            if text not in out and text not in exclude:
                out.append(text)
            if len(out) == n:
                break
        return out
