/* admc_pyfast: the per-sample call of the compiled controller as a CPython extension type.
 *
 * Built by admc.codegen.build.fast_extension() against the running interpreter's Python.h
 * (it is not part of what `admc export` copies). One `Step` object is made once per
 * controller by admc.codegen.binding._fast_step with the addresses of the C step function
 * (`double f(void *, double y, const double *sp, int n)`: admc_dmc_step or
 * admc_cascade_step), of the controller and of its two set-point buffers (one double, p
 * doubles); calling it is the closure it replaces, without the Python frame and the FFI:
 *
 *   - a float set-point (exactly `float`) goes into the scalar buffer, n = 1;
 *   - an exact numpy.ndarray, C-contiguous, native float64 and of shape (p,) is copied into
 *     the preview buffer, n = p (its fields read through numpy's headers when built with
 *     them, else its buffer exported: format "d");
 *   - anything else is handed to `slow(setpoint)` (Python), which fills the buffers itself
 *     and answers None (the scalar buffer, n = 1) or anything else (the preview, n = p);
 *   - y is converted as cffi and ctypes do (PyFloat_AsDouble), after the set-point;
 *   - with a `request` address, `service()` is called after a step that left *request
 *     nonzero; its exception propagates (the step's input is then lost, as in Python).
 *
 * The GIL is held across the C step (0.5-1 us: releasing it would cost more than it gives).
 * `keep` holds whatever owns the library and the memory behind the addresses.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

typedef double (*admc_step_fn)(void *ctl, double y, const double *sp, int n);

typedef struct {
    PyObject_HEAD
    vectorcallfunc vectorcall;
    admc_step_fn fn;
    void *ctl;
    double *sp1;
    double *spp;
    const int *request;
    int p;
    PyObject *ndarray; /* the exact type taking the buffer path */
    PyObject *slow;
    PyObject *service; /* NULL without a request */
    PyObject *keep;
} StepObject;

#ifdef ADMC_PYFAST_NUMPY
/* Built against the running numpy's headers (build.py passes -DADMC_PYFAST_NUMPY and numpy's
 * include folder when it has them, and keys the file by numpy's version): the exact ndarray's
 * own fields are read, no buffer is exported (measured 0.15-0.4 us less a closed-loop step,
 * where the export allocates its format and shape for every fresh row). Only the struct
 * accessors are used: no numpy C-API table, no import_array. */
#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION
#include <numpy/ndarraytypes.h>
#define ADMC_PREVIEW_COPY "numpy"

static int fill_preview(StepObject *self, PyObject *sp) {
    PyArrayObject *a = (PyArrayObject *)sp;
    if (PyArray_NDIM(a) != 1 || PyArray_DIMS(a)[0] != self->p || PyArray_TYPE(a) != NPY_DOUBLE ||
        !PyArray_IS_C_CONTIGUOUS(a) || !PyArray_ISNBO(PyArray_DESCR(a)->byteorder)) {
        return 0;
    }
    memcpy(self->spp, PyArray_DATA(a), (size_t)self->p * sizeof(double));
    return 1;
}
#else
/* The buffer protocol: a C-contiguous buffer of format "d" and shape (p,). */
#define ADMC_PREVIEW_COPY "buffer"

static int fill_preview(StepObject *self, PyObject *sp) {
    Py_buffer view;
    if (PyObject_GetBuffer(sp, &view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) != 0) {
        PyErr_Clear();
        return 0;
    }
    int ok = view.ndim == 1 && view.shape != NULL && view.shape[0] == self->p &&
             view.itemsize == (Py_ssize_t)sizeof(double) && view.format != NULL &&
             view.format[0] == 'd' && view.format[1] == '\0';
    if (ok) {
        memcpy(self->spp, view.buf, (size_t)self->p * sizeof(double));
    }
    PyBuffer_Release(&view);
    return ok;
}
#endif

static PyObject *step_call(StepObject *self, PyObject *y, PyObject *sp) {
    const double *buf;
    int n;
    if (PyFloat_CheckExact(sp)) {
        self->sp1[0] = PyFloat_AS_DOUBLE(sp);
        buf = self->sp1;
        n = 1;
    } else if ((PyObject *)Py_TYPE(sp) == self->ndarray && fill_preview(self, sp)) {
        buf = self->spp;
        n = self->p;
    } else {
        PyObject *r = PyObject_CallOneArg(self->slow, sp);
        if (r == NULL) {
            return NULL;
        }
        if (r == Py_None) {
            buf = self->sp1;
            n = 1;
        } else {
            buf = self->spp;
            n = self->p;
        }
        Py_DECREF(r);
    }
    double yv;
    if (PyFloat_CheckExact(y)) {
        yv = PyFloat_AS_DOUBLE(y);
    } else {
        yv = PyFloat_AsDouble(y);
        if (yv == -1.0 && PyErr_Occurred()) {
            return NULL;
        }
    }
    double u = self->fn(self->ctl, yv, buf, n);
    if (self->request != NULL && *self->request) {
        PyObject *r = PyObject_CallNoArgs(self->service);
        if (r == NULL) {
            return NULL;
        }
        Py_DECREF(r);
    }
    return PyFloat_FromDouble(u);
}

static PyObject *step_vectorcall(PyObject *obj, PyObject *const *args, size_t nargsf,
                                 PyObject *kwnames) {
    StepObject *self = (StepObject *)obj;
    Py_ssize_t nargs = PyVectorcall_NARGS(nargsf);
    if (kwnames == NULL && nargs == 2) {
        return step_call(self, args[0], args[1]);
    }
    /* the rare forms: step(y, setpoint=...), step(y=..., setpoint=...) */
    PyObject *got[2] = {NULL, NULL};
    static const char *const names[2] = {"y", "setpoint"};
    if (nargs > 2) {
        PyErr_Format(PyExc_TypeError, "step() takes 2 positional arguments but %zd were given",
                     nargs);
        return NULL;
    }
    for (Py_ssize_t i = 0; i < nargs; i++) {
        got[i] = args[i];
    }
    Py_ssize_t nkw = kwnames == NULL ? 0 : PyTuple_GET_SIZE(kwnames);
    for (Py_ssize_t i = 0; i < nkw; i++) {
        PyObject *key = PyTuple_GET_ITEM(kwnames, i);
        int slot = -1;
        for (int j = 0; j < 2; j++) {
            if (PyUnicode_CompareWithASCIIString(key, names[j]) == 0) {
                slot = j;
            }
        }
        if (slot < 0) {
            PyErr_Format(PyExc_TypeError, "step() got an unexpected keyword argument '%U'", key);
            return NULL;
        }
        if (got[slot] != NULL) {
            PyErr_Format(PyExc_TypeError, "step() got multiple values for argument '%s'",
                         names[slot]);
            return NULL;
        }
        got[slot] = args[nargs + i];
    }
    for (int j = 0; j < 2; j++) {
        if (got[j] == NULL) {
            PyErr_Format(PyExc_TypeError, "step() missing required argument: '%s'", names[j]);
            return NULL;
        }
    }
    return step_call(self, got[0], got[1]);
}

static PyObject *step_new(PyTypeObject *type, PyObject *args, PyObject *kwds) {
    unsigned long long fn, ctl, sp1, spp, request = 0;
    int p;
    PyObject *ndarray, *slow, *keep, *service = Py_None;
    static char *kwlist[] = {"fn",   "ctl",  "sp1",     "spp",     "p", "ndarray",
                             "slow", "keep", "request", "service", NULL};
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "KKKKiOOO|KO:Step", kwlist, &fn, &ctl, &sp1, &spp,
                                     &p, &ndarray, &slow, &keep, &request, &service)) {
        return NULL;
    }
    if (fn == 0 || ctl == 0 || sp1 == 0 || spp == 0 || p < 1) {
        PyErr_SetString(PyExc_ValueError, "Step: null address or p < 1");
        return NULL;
    }
    if (!PyType_Check(ndarray) || !PyCallable_Check(slow)) {
        PyErr_SetString(PyExc_TypeError, "Step: ndarray must be a type and slow callable");
        return NULL;
    }
    if (request != 0 && !PyCallable_Check(service)) {
        PyErr_SetString(PyExc_TypeError, "Step: a request needs a callable service");
        return NULL;
    }
    StepObject *self = (StepObject *)type->tp_alloc(type, 0);
    if (self == NULL) {
        return NULL;
    }
    self->vectorcall = step_vectorcall;
    self->fn = (admc_step_fn)(uintptr_t)fn;
    self->ctl = (void *)(uintptr_t)ctl;
    self->sp1 = (double *)(uintptr_t)sp1;
    self->spp = (double *)(uintptr_t)spp;
    self->p = p;
    self->request = request != 0 ? (const int *)(uintptr_t)request : NULL;
    Py_INCREF(ndarray);
    self->ndarray = ndarray;
    Py_INCREF(slow);
    self->slow = slow;
    Py_INCREF(keep);
    self->keep = keep;
    if (self->request != NULL) {
        Py_INCREF(service);
        self->service = service;
    }
    return (PyObject *)self;
}

static int step_traverse(StepObject *self, visitproc visit, void *arg) {
    Py_VISIT(self->ndarray);
    Py_VISIT(self->slow);
    Py_VISIT(self->service);
    Py_VISIT(self->keep);
    return 0;
}

static int step_clear(StepObject *self) {
    Py_CLEAR(self->ndarray);
    Py_CLEAR(self->slow);
    Py_CLEAR(self->service);
    Py_CLEAR(self->keep);
    return 0;
}

static void step_dealloc(StepObject *self) {
    PyObject_GC_UnTrack(self);
    step_clear(self);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static PyObject *step_get_p(StepObject *self, void *closure) {
    (void)closure;
    return PyLong_FromLong(self->p);
}

static PyObject *step_get_served(StepObject *self, void *closure) {
    (void)closure;
    return PyBool_FromLong(self->request != NULL);
}

static PyGetSetDef step_getset[] = {
    {"p", (getter)step_get_p, NULL, "the preview's length", NULL},
    {"served", (getter)step_get_served, NULL, "calls service() after a request", NULL},
    {NULL, NULL, NULL, NULL, NULL},
};

static PyTypeObject StepType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "admc_pyfast.Step",
    .tp_doc = "step(y, setpoint) -> float: one call of the compiled controller",
    .tp_basicsize = sizeof(StepObject),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC | Py_TPFLAGS_HAVE_VECTORCALL,
    .tp_new = step_new,
    .tp_dealloc = (destructor)step_dealloc,
    .tp_traverse = (traverseproc)step_traverse,
    .tp_clear = (inquiry)step_clear,
    .tp_vectorcall_offset = offsetof(StepObject, vectorcall),
    .tp_call = PyVectorcall_Call,
    .tp_getset = step_getset,
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT,
    .m_name = "admc_pyfast",
    .m_doc = "admc's compiled controller called without an FFI (admc.codegen.binding)",
    .m_size = -1,
};

PyMODINIT_FUNC PyInit_admc_pyfast(void) {
    if (PyType_Ready(&StepType) < 0) {
        return NULL;
    }
    PyObject *m = PyModule_Create(&module);
    if (m == NULL) {
        return NULL;
    }
    Py_INCREF(&StepType);
    if (PyModule_AddObject(m, "Step", (PyObject *)&StepType) < 0) {
        Py_DECREF(&StepType);
        Py_DECREF(m);
        return NULL;
    }
    if (PyModule_AddStringConstant(m, "PREVIEW_COPY", ADMC_PREVIEW_COPY) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
