"""``gem-lite clip-pretrain``: tiny-sim trained from scratch on the kit's renders.

``objects`` builds the scene objects (from the simulator's assets), ``scenes`` renders random
scenes and cuts object contexts, ``data`` holds the class vocabulary and samples caption batches,
``train`` runs the recipe, ``model_card`` writes the card beside the checkpoint.
"""
