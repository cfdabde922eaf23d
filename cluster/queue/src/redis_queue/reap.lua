-- Requeues jobs whose lease ran out (their worker died or lost Redis, or
-- handed the job back as failed), unless a newer job for the same object
-- is queued or the session has gone; drops the queues of sessions whose
-- gateway has gone. Each lease that ran out is an attempt at its job: at
-- the last one (or at once, for a job handed back as final) the job goes
-- to the dead-letter list and its gateway is told it failed.
-- ARGV: prefix, attempts allowed, stream lifetime ms.
-- Returns {requeued, dead-lettered}.
local P, allowed, lifetime = ARGV[1], tonumber(ARGV[2]), ARGV[3]
local t = redis.call('TIME')
local now = tonumber(t[1]) * 1000 + math.floor(tonumber(t[2]) / 1000)
local function gateway_of(s)
  return math.floor(tonumber(s) / 4294967296)
end
local function gateway_alive(s)
  return redis.call('EXISTS', P .. 'gateway:' .. gateway_of(s)) == 1
end
-- Attempts at job id of one generation, this one included.
local function attempt(id, generation)
  local last = redis.call('HGET', P .. 'attempts', id)
  local n = 1
  if last then
    local g, k = string.match(last, '^(%S*) (%d+)$')
    if g == generation then n = tonumber(k) + 1 end
  end
  redis.call('HSET', P .. 'attempts', id, generation .. ' ' .. n)
  return n
end
local requeued, dead = 0, 0
local expired = redis.call('ZRANGEBYSCORE', P .. 'inflight', '-inf', now, 'LIMIT', 0, 256)
if #expired > 0 then redis.call('HINCRBY', P .. 'stats', 'expired', #expired) end
for _, lease in ipairs(expired) do
  local s, o = string.match(lease, '^(%d+):(%d+):')
  local id = s .. ':' .. o
  local payload = redis.call('HGET', P .. 'held', lease)
  local prio = redis.call('HGET', P .. 'heldprio', lease)
  local generation = redis.call('HGET', P .. 'leasedgen', lease) or ''
  local failed = redis.call('HGET', P .. 'failed', lease)
  redis.call('HDEL', P .. 'failed', lease)
  redis.call('HDEL', P .. 'leasedgen', lease)
  if redis.call('HGET', P .. 'leased', id) == lease then redis.call('HDEL', P .. 'leased', id) end
  redis.call('ZREM', P .. 'inflight', lease)
  redis.call('HDEL', P .. 'held', lease)
  redis.call('HDEL', P .. 'heldprio', lease)
  redis.call('HDEL', P .. 'holder', lease)
  local q = P .. 'q:' .. s
  if payload and redis.call('SISMEMBER', P .. 'live', s) == 1 and gateway_alive(s) and not redis.call('ZSCORE', q, o) then
    local n = attempt(id, generation)
    local why = 'its worker stopped while rendering it'
    local final = false
    if failed then final, why = string.sub(failed, 1, 1) == '1', string.sub(failed, 2) end
    if final or n >= allowed then
      why = 'given up after ' .. n .. (n == 1 and ' attempt: ' or ' attempts: ') .. why
      redis.call('HDEL', P .. 'attempts', id)
      redis.call('LPUSH', P .. 'dead', cjson.encode({lease = lease, generation = generation, attempts = n, why = why, job = payload}))
      redis.call('LTRIM', P .. 'dead', 0, 999)
      local stream = P .. 'results:' .. gateway_of(s)
      redis.call('XADD', stream, '*', 'lease', lease, 'failed', why, 'generation', generation)
      redis.call('PEXPIRE', stream, lifetime)
      dead = dead + 1
    else
      redis.call('ZADD', q, prio, o)
      redis.call('HSET', P .. 'job', id, payload)
      if generation ~= '' then redis.call('HSET', P .. 'jobgen', id, generation) end
      if redis.call('SADD', P .. 'ringset', s) == 1 then redis.call('RPUSH', P .. 'ring', s) end
      redis.call('LPUSH', P .. 'wake', 1)
      requeued = requeued + 1
    end
  else
    redis.call('HDEL', P .. 'attempts', id)
  end
end
if requeued > 0 then
  redis.call('HINCRBY', P .. 'stats', 'requeued', requeued)
  redis.call('LTRIM', P .. 'wake', 0, 63)
end
if dead > 0 then redis.call('HINCRBY', P .. 'stats', 'dead', dead) end
for _, s in ipairs(redis.call('SMEMBERS', P .. 'live')) do
  if not gateway_alive(s) then
    local q = P .. 'q:' .. s
    for _, o in ipairs(redis.call('ZRANGE', q, 0, -1)) do
      redis.call('HDEL', P .. 'job', s .. ':' .. o)
      redis.call('HDEL', P .. 'jobgen', s .. ':' .. o)
      redis.call('HDEL', P .. 'attempts', s .. ':' .. o)
    end
    redis.call('DEL', q)
    redis.call('SREM', P .. 'live', s)
    redis.call('SREM', P .. 'ringset', s)
    redis.call('LREM', P .. 'ring', 0, s)
  end
end
return {requeued, dead}
