// Vectors of LANES floats and ints, and their conversions, loads and stores: the prelude of the
// kernels that work on LANES pixels per work-item (Runtime.program prepends it; build option LANES).

#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)
typedef CAT(float, LANES) vf;
typedef CAT(int, LANES) vi;
#define CONVERT_VI CAT(convert_int, LANES)
#define CONVERT_VF CAT(convert_float, LANES)
#define VSTORE CAT(vstore, LANES)
#define VLOAD CAT(vload, LANES)
