"""Flat array layout shared by the scene packer and the numba kernels.

The kernels see a scene as a handful of float64/int64 arrays (like the tracer's
:mod:`scatterlib.kernel_params`); the column indices below are the one definition of that
layout. Rows: one per shape (``shp_i``, ``shp_f``), medium (``med``), light (``lgt_i``,
``lgt_f``); the camera is one vector ``cam``; triangles of all meshes are rows of ``tri``
(world coordinates, 9 columns: vertices a, b, c) indexed by the BVH arrays ``bvh_f`` (node
bounds: min xyz, max xyz) and ``bvh_i`` (first child or first triangle, count (0 = inner
node), second child); ``par``/``ipar`` hold run settings.
"""

# --- shapes: shp_i columns
SI_TYPE, SI_KIND, SI_MED, SI_LIGHT, SI_TRI0, SI_NTRI, SI_NODE0 = range(7)
N_SI = 8
# shape types
SHAPE_HALFSPACE, SHAPE_SLAB, SHAPE_SPHERE, SHAPE_BOX, SHAPE_RECT, SHAPE_MESH = range(6)
# shape kinds
KIND_MATCHED, KIND_DIELECTRIC, KIND_DIFFUSE, KIND_EMITTER = range(4)

# --- shapes: shp_f columns
SF_P = 0      # 3: point / centre
SF_N = 3      # 3: outward normal (halfspace, slab top, rectangle front)
SF_S = 6      # scalar: slab thickness, sphere radius
SF_H = 7      # 3: half sizes (box: x, y, z; rectangle: u, v)
SF_R = 10     # 9: rotation, row-major, columns = local axes in world (box; rectangle: u, v, n)
SF_IOR = 19   # index of refraction inside (containers)
SF_RHO = 20   # 3: diffuse reflectance (opaque surfaces)
SF_LE = 23    # 3: emitted radiance (emitter shapes)
SF_AREA = 26  # surface area (emitter shapes)
N_SF = 28

# --- media: med columns (per scene unit)
M_SS, M_SA, M_G, M_ST = 0, 3, 6, 9
N_MED = 12

# --- lights: lgt_i columns
LI_TYPE, LI_SHAPE, LI_PATH, LI_CUR = range(4)   # LI_CUR: container holding the light (-1: none)
N_LI = 4
LIGHT_BEAM, LIGHT_SPOT, LIGHT_SPHERE, LIGHT_RECT, LIGHT_ENV = range(5)
# lgt_f columns
LF_P = 0      # 3: origin / position / centre
LF_D = 3      # 3: direction (beam, spot axis)
LF_W = 6      # 3: beam or spot power; area or environment radiance
LF_COS = 9    # spot: cosine of the cone half-angle
LF_SEL = 10   # probability of choosing this light (path: next-event estimation; light: emission)
N_LF = 12

# --- camera vector
C_TYPE = 0    # 0 orthographic, 1 perspective
C_POS = 1     # 3
C_FWD = 4     # 3
C_RIGHT = 7   # 3
C_UP = 10     # 3
C_HALFW = 13  # orthographic: width / 2; perspective: tan(fov / 2)
C_HALFH = 14
C_W = 15
C_H = 16
C_APIX = 17   # pixel area on the image plane (perspective: the plane at distance 1)
N_CAM = 18
CAM_ORTHO, CAM_PERSP = 0, 1

# --- run settings
P_EPS = 0        # ray offset off surfaces (scene length units)
N_PAR = 2
IP_NSHAPE, IP_NLIGHT, IP_NPATHLIGHT, IP_ENV, IP_RRDEPTH, IP_MAXEVENTS, IP_MAXSCATTER = range(7)
# IP_MAXSCATTER: paths keep at most this many scattering events (medium or diffuse surface;
# integrator key max_scatter; unlimited = IP_MAXEVENTS' guard)
N_IPAR = 8

# --- per-run counters returned by kernels
K_SEGMENTS, K_SCATTER, K_NONFINITE, K_TRUNCATED = range(4)
N_COUNT = 4
