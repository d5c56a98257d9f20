// The abstract evaluation of MaskProof.h.
#include "MaskProof.h"

#include <cmath>

#include "Values.h"

namespace etac::mask {

namespace {

using Result = std::optional<Abstract>;

bool isInt(double x) {
  return std::isfinite(x) && x == std::floor(x);
}

Abstract constant(double c, bool boolean = false) {
  Abstract r;
  r.a.c0 = c;
  r.a.integral = isInt(c);
  r.boolean = boolean;
  return r;
}

Result fail(std::string &why, const std::string &reason) {
  if (why.empty()) why = reason;
  return std::nullopt;
}

// Index coefficients of size-1 axes multiply an index that is always 0.
void dropUnitAxes(Abstract &r, const TensorType &t) {
  if (!t.ranked) return;
  for (auto it = r.a.coef.begin(); it != r.a.coef.end();) {
    int k = it->first;
    bool unit = k > static_cast<int>(t.rank()) ||
                (t.dims[t.rank() - k].isConstant() && t.dims[t.rank() - k].value() == 1);
    it = unit || it->second == 0 ? r.a.coef.erase(it) : std::next(it);
  }
}

Affine combine(const Affine &x, const Affine &y, double sy) {
  Affine r = x;
  for (auto [k, c] : y.coef) r.coef[k] += sy * c;
  for (auto it = r.coef.begin(); it != r.coef.end();) it = it->second == 0 ? r.coef.erase(it) : std::next(it);
  r.c0 += sy * y.c0;
  r.integral = x.integral && y.integral && isInt(sy);
  return r;
}

Affine scaled(const Affine &x, double s) {
  Affine r;
  r.c0 = x.c0 * s;
  for (auto [k, c] : x.coef)
    if (c * s != 0) r.coef[k] = c * s;
  r.integral = x.integral && isInt(s);
  return r;
}

bool sameAffine(const Affine &x, const Affine &y) {
  return x.coef == y.coef && x.c0 == y.c0;
}

// Not(a >= 0) on integers: -a - 1 >= 0.
Affine negated(const Affine &a) {
  Affine r = scaled(a, -1);
  r.c0 -= 1;
  return r;
}

// The values of x and y as selects on one condition (constants are selects
// with both values equal), or false.
bool alignSelects(const Abstract &x, const Abstract &y, Affine &cond, double v[2][2]) {
  const Abstract *sel = x.select ? &x : y.select ? &y : nullptr;
  if (!sel) return false;
  cond = sel->a;
  const Abstract *in[2] = {&x, &y};
  for (int i = 0; i < 2; ++i) {
    const Abstract &z = *in[i];
    if (!z.select) {
      if (!z.a.isConstant()) return false;
      v[i][0] = v[i][1] = z.a.c0;
    } else if (sameAffine(z.a, cond)) {
      v[i][0] = z.tv, v[i][1] = z.fv;
    } else if (cond.integral && z.a.integral && sameAffine(negated(z.a), cond)) {
      v[i][0] = z.fv, v[i][1] = z.tv;
    } else {
      return false;
    }
  }
  return true;
}

template <typename F>
Result binary(const Abstract &x, const Abstract &y, F f, bool linear, double ys, std::string &why) {
  if (!x.select && !y.select) {
    if (linear) {  // affine +- affine
      Abstract r;
      r.a = combine(x.a, y.a, ys);
      return r;
    }
    if (x.a.isConstant() && y.a.isConstant()) return constant(f(x.a.c0, y.a.c0));
    // Products of an affine with a constant.
    if (y.a.isConstant()) {
      Abstract r;
      r.a = scaled(x.a, f(1.0, y.a.c0));
      return r;
    }
    return fail(why, "a product of two index-dependent values");
  }
  Affine cond;
  double v[2][2];
  if (!alignSelects(x, y, cond, v)) return fail(why, "two selects on different conditions");
  Abstract r;
  r.select = true;
  r.a = cond;
  r.tv = f(v[0][0], v[1][0]);
  r.fv = f(v[0][1], v[1][1]);
  return r;
}

// A constant table [.., R, C] (leading dims 1) as "j - i - t >= 0 ? A : B".
Result table(const Tensor &t, std::string &why) {
  if (t.numel() == 1) return constant(t.getDouble(0), t.dtype() == DType::Bool);
  if (t.rank() < 2) return fail(why, "a constant vector");
  for (size_t i = 0; i + 2 < t.rank(); ++i)
    if (t.dim(i) != 1) return fail(why, "a constant with a leading dim > 1");
  int64_t rows = t.dim(t.rank() - 2), cols = t.dim(t.rank() - 1);
  double above = t.getDouble(cols - 1), below = t.getDouble((rows - 1) * cols);
  if (above == below) {  // one value everywhere
    for (int64_t i = 0; i < t.numel(); ++i)
      if (t.getDouble(i) != above) return fail(why, "a constant table that is not a triangle of two values");
    return constant(above, t.dtype() == DType::Bool);
  }
  int64_t first = 0;  // the first column of row 0 with the upper value
  while (first < cols && t.getDouble(first) != above) ++first;
  auto at = [&](int64_t i, int64_t j) { return t.getDouble(i * cols + j); };
  for (int64_t i = 0; i < rows; ++i)
    for (int64_t j = 0; j < cols; ++j) {
      double x = at(i, j);
      bool upper = j - i >= first;
      if (x != (upper ? above : below))
        return fail(why, "a constant table that is not a triangle of two values");
    }
  Abstract r;
  r.select = true;
  r.a.coef = {{1, 1.0}, {2, -1.0}};
  r.a.c0 = static_cast<double>(-first);
  r.tv = above;
  r.fv = below;
  r.boolean = t.dtype() == DType::Bool;
  return r;
}

// Remaps axes k (from the right) of a rank-r input to those of an output
// whose axes [inserted] are new (Unsqueeze) .
void remap(Abstract &r, const std::map<int, int> &m) {
  std::map<int, double> c;
  for (auto [k, v] : r.a.coef) c[m.at(k)] = v;
  r.a.coef = c;
}

Result eval(const Value *v, std::string &why, int depth);

Result evalOp(const Op &o, const Value *v, std::string &why, int depth) {
  auto in = [&](size_t i) { return eval(o.input(i), why, depth + 1); };
  const std::string &k = o.kind;
  if (k == "Constant") return table(o.getTensor("value"), why);
  if (k == "ConstantOfShape") {
    if (!o.hasAttr("value")) return constant(0);
    const Tensor &t = o.getTensor("value");
    return constant(t.getDouble(0), t.dtype() == DType::Bool);
  }
  if (k == "Positions") {
    Abstract r;
    r.a.coef[1] = 1;
    return r;
  }
  if (k == "Range") {
    const Tensor *s = constantOf(o.input(0)), *d = constantOf(o.input(2));
    if (!s || !d || s->numel() != 1 || d->numel() != 1 || d->getDouble(0) != 1)
      return fail(why, "a Range whose start and delta (1) are not constants");
    Abstract r;
    r.a.coef[1] = 1;
    r.a.c0 = s->getDouble(0);
    r.a.integral = isInt(r.a.c0);
    return r;
  }
  if (k == "Identity") return in(0);
  if (k == "Cast") {
    Result x = in(0);
    if (!x) return x;
    DType to = v->type.dtype;
    if (to == DType::Bool) {
      if (!x->select && !x->a.isConstant()) return fail(why, "a Cast of an index to bool");
      if (x->select)
        x->tv = x->tv != 0, x->fv = x->fv != 0;
      else
        x->a.c0 = x->a.c0 != 0;
      x->boolean = true;
    } else {
      x->boolean = false;
      if (!isFloat(to)) {
        bool integral = x->select ? isInt(x->tv) && isInt(x->fv) : x->a.integral;
        if (!integral) return fail(why, "a Cast to an integer of a non-integer value");
      }
    }
    return x;
  }
  if (k == "Unsqueeze" || k == "Squeeze" || k == "Reshape" || k == "Expand") {
    Result x = in(0);
    if (!x) return x;
    // The non-unit dims, aligned from the right, must correspond one to one.
    const TensorType &a = o.input(0)->type, &b = v->type;
    if (!a.ranked || !b.ranked) return fail(why, k + " of an unranked value");
    if (k == "Expand") return x;  // right-aligned broadcast keeps each axis
    std::vector<int> ia, ib;
    auto unit = [](const Dim &d) { return d.isConstant() && d.value() == 1; };
    for (size_t i = 0; i < a.rank(); ++i)
      if (!unit(a.dims[i])) ia.push_back(static_cast<int>(a.rank() - i));
    for (size_t i = 0; i < b.rank(); ++i)
      if (!unit(b.dims[i])) ib.push_back(static_cast<int>(b.rank() - i));
    if (ia.size() != ib.size()) return fail(why, k + " that merges or splits index axes");
    std::map<int, int> m;
    for (size_t i = 0; i < ia.size(); ++i) {
      if (a.dims[a.rank() - ia[i]] != b.dims[b.rank() - ib[i]]) return fail(why, k + " that changes an axis");
      m[ia[i]] = ib[i];
    }
    remap(*x, m);
    return x;
  }
  if (k == "Slice") {
    Result x = in(0);
    if (!x) return x;
    auto st = constInts(o.input(1));
    std::optional<std::vector<int64_t>> ax, steps;
    if (o.input(3)) ax = constInts(o.input(3));
    if (o.input(4)) steps = constInts(o.input(4));
    if (!st || (o.input(3) && !ax) || (o.input(4) && !steps)) return fail(why, "a Slice by non-constants");
    int64_t rank = static_cast<int64_t>(o.input(0)->type.rank());
    for (size_t i = 0; i < st->size(); ++i) {
      if ((steps && (*steps)[i] != 1) || (*st)[i] < 0)
        return fail(why, "a Slice with a step or negative start");
      int64_t axis = ax ? (*ax)[i] : static_cast<int64_t>(i);
      if (axis < 0) axis += rank;
      int kk = static_cast<int>(rank - axis);
      double s = static_cast<double>((*st)[i]);
      // index x_k of the input = x_k of the output + start
      auto shift = [&](Affine &a) {
        auto it = a.coef.find(kk);
        if (it != a.coef.end()) a.c0 += it->second * s;
      };
      shift(x->a);
    }
    return x;
  }
  if (k == "Trilu") {
    Result x = in(0);
    if (!x) return x;
    double diag = 0;
    if (o.input(1)) {
      const Tensor *t = constantOf(o.input(1));
      if (!t || t->numel() != 1) return fail(why, "a Trilu by a non-constant diagonal");
      diag = t->getDouble(0);
    }
    if (x->select || !x->a.isConstant()) return fail(why, "a Trilu of a non-constant");
    Abstract r;
    r.select = true;
    r.tv = x->a.c0;
    r.fv = 0;
    r.boolean = x->boolean;
    if (o.getInt("upper", 1))
      r.a.coef = {{1, 1.0}, {2, -1.0}}, r.a.c0 = -diag;  // j - i >= k
    else
      r.a.coef = {{1, -1.0}, {2, 1.0}}, r.a.c0 = diag;  // j - i <= k
    r.a.integral = isInt(diag);
    return r;
  }
  if (k == "Greater" || k == "Less" || k == "GreaterOrEqual" || k == "LessOrEqual") {
    Result x = in(0), y = in(1);
    if (!x || !y) return std::nullopt;
    if (x->select || y->select) return fail(why, k + " of selects");
    bool less = k == "Less" || k == "LessOrEqual", strict = k == "Greater" || k == "Less";
    Abstract r;
    r.select = true;
    r.boolean = true;
    r.tv = 1;
    r.fv = 0;
    r.a = less ? combine(y->a, x->a, -1) : combine(x->a, y->a, -1);
    if (strict) {
      if (!r.a.integral) return fail(why, k + " of non-integer values");
      r.a.c0 -= 1;  // a > 0 on integers: a - 1 >= 0
    }
    if (r.a.isConstant()) return constant(r.a.c0 >= 0, true);
    return r;
  }
  if (k == "Not") {
    Result x = in(0);
    if (!x) return x;
    if (x->select)
      std::swap(x->tv, x->fv);
    else
      x->a.c0 = x->a.c0 == 0;
    return x;
  }
  if (k == "Neg") {
    Result x = in(0);
    if (!x) return x;
    if (x->select)
      x->tv = -x->tv, x->fv = -x->fv;
    else
      x->a = scaled(x->a, -1);
    return x;
  }
  if (k == "Add" || k == "Sub" || k == "Mul" || k == "Div" || k == "And" || k == "Or") {
    Result x = in(0), y = in(1);
    if (!x || !y) return std::nullopt;
    if (k == "Div" && (y->select || !y->a.isConstant() || y->a.c0 == 0))
      return fail(why, "a Div by a non-constant");
    if (k == "Mul" && !x->select && !x->a.isConstant() && !y->select) std::swap(x, y);
    Result r;
    if (k == "Add")
      r = binary(
          *x, *y, [](double a, double b) { return a + b; }, true, 1, why);
    if (k == "Sub")
      r = binary(
          *x, *y, [](double a, double b) { return a - b; }, true, -1, why);
    if (k == "Mul")
      r = binary(
          *x, *y, [](double a, double b) { return a * b; }, false, 1, why);
    if (k == "Div")
      r = binary(
          *x, *y, [](double a, double b) { return a / b; }, false, 1, why);
    if (k == "And")
      r = binary(
          *x, *y, [](double a, double b) { return double(a != 0 && b != 0); }, false, 1, why);
    if (k == "Or")
      r = binary(
          *x, *y, [](double a, double b) { return double(a != 0 || b != 0); }, false, 1, why);
    if (r) r->boolean = k == "And" || k == "Or";
    return r;
  }
  if (k == "Where") {
    Result c = in(0), x = in(1), y = in(2);
    if (!c || !x || !y) return std::nullopt;
    if (!c->select) {
      if (!c->a.isConstant()) return fail(why, "a Where on an index");
      return c->a.c0 != 0 ? x : y;
    }
    // On each side of the condition's split, the value of x or of y.
    Affine cond;
    double xv[2][2], yv[2][2];
    if (!alignSelects(*c, *x, cond, xv) || !alignSelects(*c, *y, cond, yv))
      return fail(why, "a Where of selects on other conditions");
    Abstract r = *c;
    r.tv = c->tv != 0 ? xv[1][0] : yv[1][0];
    r.fv = c->fv != 0 ? xv[1][1] : yv[1][1];
    r.boolean = x->boolean && y->boolean;
    return r;
  }
  return fail(why, "a " + k + " (" + o.describe() + ") in the mask");
}

Result eval(const Value *v, std::string &why, int depth) {
  if (depth > 48) return fail(why, "a mask computation deeper than 48 ops");
  if (!v || !v->producer) return fail(why, "a mask that depends on a graph input");
  Result r = evalOp(*v->producer, v, why, depth);
  if (r) {
    dropUnitAxes(*r, v->type);
    // A select on a condition with no index is a constant.
    if (r->select && r->a.isConstant()) *r = constant(r->a.c0 >= 0 ? r->tv : r->fv, r->boolean);
  }
  return r;
}

}  // namespace

std::optional<Abstract> evaluate(const Value *v, std::string &why) {
  return eval(v, why, 0);
}

Causal causalRegion(const Abstract &m) {
  if (!m.select || !m.a.integral) return Causal::No;
  std::map<int, double> future{{1, 1.0}, {2, -1.0}}, past{{1, -1.0}, {2, 1.0}};
  if (m.a.coef == future && m.a.c0 == -1) return Causal::Future;  // j - i - 1 >= 0
  if (m.a.coef == past && m.a.c0 == 0) return Causal::Past;       // i - j >= 0
  return Causal::No;
}

}  // namespace etac::mask
