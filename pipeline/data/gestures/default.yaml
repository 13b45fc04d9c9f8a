# The default mapping of PRTM commands to library gestures (paper section 4.5: each user
# chooses). Stop is a static gesture, recognised while it is held; the others when done.
# SG1 and SG3 are the pair the paper found confused, so neither is used.
attention: DG1      # wave the raised right arm
select: SG7         # both arms out to the sides (T)
validation: SG2     # both arms stretched forward
stop: SG4           # stop sign, palm out
abort: SG5          # forearms crossed (X)
initialize: DG3+SG6 # composed: sweep the right arm, then raise the left arm
next: DG2           # beckon (sequence mode)
