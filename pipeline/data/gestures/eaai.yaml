# PRTM commands on the EAAI inertial-gestures bundle (layouts/eaai.yaml; a DG head, G1..G9).
# The dataset's readme numbers the gestures 1 to 9 and shows them in a video only (not in
# ../shared/datasets), so the choice rests on how well each is told apart: the CNN's
# leave-subject-out confusions on the development subjects 1-10 (bench/real_data.py; never
# 11-20). G1, G4, G6, G7 and G9 are never read as one another there (recall 100, 100, 100,
# 100 and 94 %); G3 and G5 are read as G1/G2/G4 and as G6, and G8 as G7/G9, so they stay free.
# Every gesture is a DG, so Stop too is recognised when its motion ends, not while held; there
# is no SG head, hence no composed gesture and no initialize. The order G1, G4, G6, G7, G9 is
# the order of each recording, which then walks the PRTM's dialogue once.
attention: G1
select: G4
validation: G6
stop: G7        # the safety command: read right in 96 of 96 development samples
abort: G9
