# Occupancy grids (SPEC §4): 0.1 m cells over 20 m x 20 m around the robot.
resolution: 0.1
size: 20.0
obstacle_height: 0.10   # a LiDAR return higher than this above the floor occupies its cell
blind_range: null       # the LiDAR blind-spot radius (m) of the fusions' zones; null: the VLP-16's at the frames' LiDAR height (2.28 m at 0.61 m)
image_weight: 0.3       # image confidence outside the blind spot where the LiDAR saw something
image_probabilities: true  # uncertainty-aware fusion uses the image detector's probabilities (log-odds)
image_source: svm       # the fusions' image evidence: svm (HOG + SVM, the paper) or a head (head:grey)
image_source_alt: head:grey   # the *_head fusion rows (method=fusion_*_head): a second image source
online:                 # the methods that learn along a sequence (SPEC §4 items 8-10; fusionnet.eval.online_methods)
  resolution: ${ogm.resolution}
  size: ${ogm.size}
  memory:               # fusionnet.ogm.memory.LidarMemory
    window: 3.0         # seconds of sweeps kept
    decay: 1.5          # s: evidence decays as exp(-age / decay)
    obstacle_height: ${ogm.obstacle_height}
    l_occ: 2.0          # log-odds of a return above obstacle_height
    l_free: -1.0        # log-odds of a beam grazing the floor (scaled down to 0 at free_height)
    free_height: 0.15   # m: a beam passing this high or higher above a cell says nothing about it
    l_raised: 2.0       # log-odds of a cell with returns clearly above the floor but below obstacle_height
    raised_sigma: 3.0   # "clearly": this many floor-noise sigmas (measured per sweep) above the sweep's floor plane
  image_model: knn      # the online image detector: knn (the k-NN vote of `selfsup`) or conv (fusionnet.fsd.conv_detector.ConvDetector, an FCN trained online: row image_selfsup_conv; docs/benchmarks.md)
  conv:                 # fusionnet.fsd.conv_detector.ConvDetector (image_model: conv)
    stride: 2           # pixels per cell side (the network runs at the image's size / stride)
    width: 16           # hidden channels
    steps: 8            # Adam steps per frame
    batch: 8            # crops per step
    crop: 32            # crop side (cells)
    lr: 0.01
    buffer_frames: 8    # the latest frames the crops are drawn from
    calib_pixels: 3000  # held-out labelled cells per frame for the Platt scaling
    warmup: 100         # steps taken by the first frames' lessons before `steps` per frame
  selfsup:              # fusionnet.fsd.selfsup.SelfSupervisedDetector (image_model: knn)
    per_frame: 3000     # LiDAR-labelled pixels sampled per frame (half free, half occupied)
    buffer_frames: 8    # the latest frames whose samples make the bank
    bank: 2048          # samples that vote
    k: 15               # neighbours per vote
    stride: 2           # vote on every 2nd pixel each way (nearest upsampled)
    refine: false       # true: vote coarse to fine (every 4th pixel first; the 2nd only where those disagree): about half the vote's time
    refine_budget: 0.5  # refine: when more than this share of the pixels between coarse ones would need their own vote, the coarse vote stands
  stream:               # fusionnet.fsd.stream.StreamSettings: what a faulty stream withholds (docs/stream_faults.md)
    min_returns: 50     # a sweep with fewer finite returns is blind (not in the memory, no depth, no lesson)
    jump_distance: 1.0  # m a pose may leave the constant-velocity prediction before it counts as a relocalisation (memories reset)
    jump_angle: 0.5     # rad the rotation may leave the constant-rate prediction
    max_accel: 10.0     # m/s^2 the platform may accelerate (widens jump_distance over long gaps)
    dark: 8             # grey level (0-255) at or below which a pixel is black
    bright: 247         # at or above which it is saturated
    unusable_fraction: 0.9  # the share of black (or saturated) pixels that makes an image unusable
    min_contrast: 2.0   # grey-level standard deviation below which an image is flat (a lens cap)
  label_free: -0.5      # memory log-odds below this: a free training pixel
  label_occupied: 1.0   # above this: an occupied one
  label_confirm: 0.9    # blind spot: a remembered obstacle is an occupied label only where the detector's P(free) is below this (a moved object's trail is not)
