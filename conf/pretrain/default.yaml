# VoxNet pretraining on the synthetic 3D object set (stand-in for Sydney Urban Objects; brrt.learning.objects).
# Train and test are different object instances (independent seed streams); each instance is scanned `views`
# times from random viewpoints with a random yaw (rotation augmentation).
n_per_class_train: 120
n_per_class_test: 30
views: 3
classes: null          # null: all 10 classes (person, pole, tree, car, box, barrel, table, chair, wall_opening, ring)
epochs: 20             # the paper: about 20 epochs
batch_size: 64
lr: 0.001
weight_decay: 0.0
optimizer: adam        # adam | sgd (momentum 0.9)
seed: 0
threads: 2             # torch intra-op threads
device: cpu            # cpu | cuda | cuda:N (an error where CUDA is missing, never a silent fallback)
save_dataset: true     # also write data/pretrain/objects.npz
