# CLIP zero-shot classes of `rgs-train label clip` (rgs_train/label_clip.py).
#
# The paper (Patch-wise Pseudo-labeling with CLIP) relies on CLIP telling apart the common
# elements sand, water and coral. Each class below has a `role` in the labelling rule:
#   coral      a patch CLIP matches to this class is `coral`;
#   no_deploy  a patch CLIP matches to this class (sand, water) is `no_deploy`;
#   other      a patch CLIP matches to this class matches neither Coral nor No Deploy: it is
#              one of the "remaining patches" that become `deploy` in a Deploy image.
# Without an `other` class every patch would match coral, sand or water and a Deploy image
# would give no `deploy` patch at all; `min_prob` makes a patch whose best class is below it
# count as remaining too.
#
# A class's text embedding is the normalised mean of its prompts' normalised embeddings
# (CLIP's prompt ensembling); a patch's class probabilities are
# softmax(logit_scale * cosine(patch, class)).
logit_scale: 100.0
min_prob: 0.0
classes:
  coral:
    role: coral
    prompts:
      - a photo of coral
      - an underwater photo of coral
      - an underwater photo of live coral on a reef
  sand:
    role: no_deploy
    prompts:
      - a photo of sand
      - an underwater photo of sand
      - an underwater photo of a sandy seafloor
  water:
    role: no_deploy
    prompts:
      - a photo of water
      - an underwater photo of open water
      - an underwater photo of blue water
  rock:
    role: other
    prompts:
      - a photo of rock
      - an underwater photo of rocky seafloor
      - an underwater photo of rubble and bare hard substrate
