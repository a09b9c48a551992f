"""The weighted grammar of the instruction writer: every wording, as rules keyed by symbol.

Alternatives are separated by "|"; a trailing "*N" weights one N times (default 1); "<symbol>" expands another
rule and "{slot}" is filled by the planner; an empty alternative says nothing. :class:`~.expand.Grammar`
expands them.
"""

from __future__ import annotations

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
